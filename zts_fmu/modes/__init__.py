"""Modes from measurements: identification from a TCP trace, the mode map and designs from it."""
