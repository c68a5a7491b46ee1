"""Stages: the only code that touches files (generate, train, evaluate, report) and their I/O helpers."""
