"""Shared pytest fixtures (helpers live in tests/helpers.py)."""

import os

os.environ.setdefault("OMP_NUM_THREADS", "2")
