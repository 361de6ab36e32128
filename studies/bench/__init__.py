"""Micro-benchmarks of our implementations against peer libraries (``auvoa bench``)."""
