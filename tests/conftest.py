"""Shared test helpers."""

from __future__ import annotations

# rgb_array rendering is offscreen and needs no display. Without one, hrl_highway.envs selects SDL's dummy
# drivers, and the envs' viewer draws under them (highway-env's own would skip drawing).

try:  # keep torch to one thread: the machine has two cores and tests run beside each other
    import torch

    torch.set_num_threads(1)
except ImportError:  # pragma: no cover
    pass
