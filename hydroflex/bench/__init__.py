"""Benchmarks: hydroflex against what users would pick instead (``hydroflex bench``)."""
