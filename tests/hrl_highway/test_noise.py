"""The noise-sensitivity study: the noise reaches what a policy sees, bad scales are refused."""

from __future__ import annotations

import numpy as np
import pytest

from hrl_highway.evaluation import EvaluationError, _maneuver_env_and_policy
from hrl_highway.noise import noise_sensitivity


def test_noise_changes_what_a_policy_sees(smoke_run, tmp_path):
    """The untrained smoke networks may drive alike under any noise; what they observe must change."""
    observations = {}
    for m in (0.0, 10.0):
        env, _ = _maneuver_env_and_policy(str(smoke_run), "lane_keeping_left", m, {})
        obs, _ = env.reset(seed=3)
        observations[m] = obs["lateral"]
        assert env.unwrapped.config["noise_scale"] == m
    assert not np.allclose(observations[0.0], observations[10.0])
    with pytest.raises(EvaluationError, match="noise scales must be >= 0"):
        noise_sensitivity(smoke_run, tmp_path, scales=[-1.0])
