"""Benchmarks behind `raed bench ...`: each prints JSON lines, the last a summary."""
