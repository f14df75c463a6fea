"""Benchmarks behind ``thumbopt bench``: each module measures one thing against a same-run baseline."""
