"""Benchmarks run by `make bench` (tools/bench.py); not tests: they assert nothing."""
