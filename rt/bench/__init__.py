"""Benchmark suites over rigs: the paper's experiment (``paper``), shadow estimators (``shadow``), figures."""
