"""Ready-made cases: benchmarks and the filter channel."""
