"""Throughput and memory benchmarks: env steps, learner updates, whole training runs, the soak."""
