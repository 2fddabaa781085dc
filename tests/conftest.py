"""Shared test set-up: headless rendering and a non-interactive matplotlib backend."""

import os

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("MPLBACKEND", "Agg")
