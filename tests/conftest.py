"""Shared test helpers."""

from __future__ import annotations

# rgb_array rendering is offscreen and needs no display; SDL_VIDEODRIVER=dummy must not be set,
# since highway-env's viewer then skips drawing altogether.

try:  # keep torch to one thread: the machine has two cores and tests run beside each other
    import torch

    torch.set_num_threads(1)
except ImportError:  # pragma: no cover
    pass
