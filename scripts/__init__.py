"""Command-line scripts: demo, benchmarks, paper reproductions, training and comparison."""
