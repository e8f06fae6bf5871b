"""Benchmarks: experiment runners that print tables and write JSON."""
