"""Benchmarks, the paper's tables and figures, and the ``f2f`` command line."""
