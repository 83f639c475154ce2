"""Benchmarks: ``python -m bench`` (``make bench``) runs every module in BENCHES."""
