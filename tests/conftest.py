"""Shared test set-up: headless rendering, a non-interactive matplotlib backend, and
reproducible property-based tests (hypothesis draws the same examples on every run)."""

import os

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("MPLBACKEND", "Agg")

try:
    from hypothesis import settings
except ImportError:  # pragma: no cover - hypothesis is in the dev extra
    pass
else:
    settings.register_profile("facl_nav", derandomize=True, deadline=None)
    settings.load_profile("facl_nav")
