"""Benchmarks: ``kasumi bench estimate|composite|recomposite`` (see :mod:`core.cli.bench`)."""
