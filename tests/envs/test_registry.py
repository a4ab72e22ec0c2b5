"""The registry's entries agree with one another and with the envs they name."""

from __future__ import annotations

import gymnasium as gym
import pytest

import hrl_highway.envs  # noqa: F401  (registration)
from hrl_highway.envs import ENV_IDS, registry
from hrl_highway.envs.controllers import stand_in_policies
from hrl_highway.envs.indicators import SUBSETS


@pytest.mark.parametrize("stage", registry.STAGES.values(), ids=list(registry.STAGES))
def test_stage_entry_is_consistent(stage):
    assert stage.env_id in ENV_IDS
    assert set(stage.networks) <= set(SUBSETS)
    order = list(registry.STAGES)
    assert all(order.index(p) < order.index(stage.name) for p in stage.prerequisites), "prerequisites train first"
    if stage.handover is not None:
        handover = registry.STAGES[stage.handover]
        assert handover.keeps_lane and handover.lane == stage.lane and stage.handover in stage.prerequisites
    if stage.maneuver is not None:
        assert 0 <= stage.maneuver < len(registry.MANEUVERS)
    assert stage.lane in (None, *registry.LANES)


@pytest.mark.parametrize("stage", registry.STAGES.values(), ids=list(registry.STAGES))
def test_stage_env_observes_the_stage_networks(stage):
    """The env made from the entry (its id and fixed env config) observes the entry's indicator subsets."""
    config = dict(stage.env_config)
    if stage.option_policy:  # the options env has no default maneuver policies
        config["maneuver_policies"] = stand_in_policies()
    env = gym.make(stage.env_id, config=config)
    try:
        if not stage.option_policy:
            assert env.unwrapped.networks == stage.networks
        else:
            assert env.action_space == gym.spaces.Discrete(len(registry.MANEUVERS))
            assert env.observation_space.shape == (len(SUBSETS[stage.networks[0]]),)
    finally:
        env.close()


def test_maneuver_and_task_listings():
    assert registry.MANEUVER_STAGES == tuple(s.name for s in registry.maneuver_stages())
    assert all(registry.STAGES[name].evaluation == registry.MANEUVER_EVALUATION for name in registry.MANEUVER_STAGES)
    assert [s.name for s in registry.STAGES.values() if s.option_policy] == [registry.option_stage().name]
    for policy in registry.TASK_POLICIES.values():
        assert registry.STAGES[policy.stage].evaluation == registry.TASK_EVALUATION
        assert set(policy.stages) <= set(registry.STAGES) and policy.master in (None, "network", "rule")
