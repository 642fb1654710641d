"""Code the benchmarks share; not a benchmark itself (`make benchmark` runs only benchmarks/*.py)."""
