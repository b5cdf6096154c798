"""Procedural limbs and shape measures shared by the tests, benchmarks and sample generator
(not part of the add-on)."""
