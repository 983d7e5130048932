"""Training runs: the shared run machinery, the off- and on-policy trainers, the demos and prior they need, `train`."""
