"""Shared fixtures for survnet's tests."""

import os

# Headless figures everywhere.
os.environ.setdefault("MPLBACKEND", "Agg")
