"""Test episodes of trained runs and their statistics: the evaluation store, Wilson/McNemar/IQM, finding runs."""
