"""Shared test helpers."""

from __future__ import annotations

import os

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")

try:  # keep torch to one thread: the machine has two cores and tests run beside each other
    import torch

    torch.set_num_threads(1)
except ImportError:  # pragma: no cover
    pass
