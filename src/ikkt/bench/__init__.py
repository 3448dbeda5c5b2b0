"""Benchmarks, runnable as ``ikkt bench ...`` or ``python benchmarks/<name>.py``."""
