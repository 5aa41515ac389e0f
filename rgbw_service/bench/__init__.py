"""Benchmarks behind ``rgbw bench NAME`` (speed is measured here, never in unit tests)."""
