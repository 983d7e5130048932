"""Scenarios: catalogue loading, validation of user files, netconvert wrapper."""
