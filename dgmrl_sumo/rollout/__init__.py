"""Whole episodes: running a driver on an env (in worker processes), recording demonstrations."""
