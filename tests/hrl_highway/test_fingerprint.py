"""Trajectory fingerprints: equal for equal trajectories, different otherwise."""

from __future__ import annotations

import pytest

from hrl_highway.benchmarks.fingerprint import _feed, _layout, trajectory_fingerprint
from hrl_highway.cli import main


@pytest.mark.parametrize("stage, steps", [("lane_change_left", 60), ("master", 4)])
def test_a_block_batched_and_not_gives_the_same_digest_and_another_seed_another(stage, steps):
    multi = trajectory_fingerprint(stage, "multi", 3, steps, seed=5)
    assert multi == trajectory_fingerprint(stage, "multi", 3, steps, seed=5)  # a function of the seeds
    assert multi == trajectory_fingerprint(stage, "batched", 3, steps, seed=5)  # the same trajectories, batched
    assert multi != trajectory_fingerprint(stage, "multi", 3, steps, seed=6)


def test_the_digest_sees_the_actions_and_the_structure():
    assert (trajectory_fingerprint("lane_keeping_left", "multi", 2, 30, seed=5, random_share=0.0)
            != trajectory_fingerprint("lane_keeping_left", "multi", 2, 30, seed=5, random_share=0.5))
    import hashlib

    def digest(value) -> str:
        h = hashlib.sha256()
        _feed(h, value)
        return h.hexdigest()

    assert digest({"a": 1.0, "b": [1, 2]}) == digest({"b": [1, 2], "a": 1.0})
    assert digest([[1.0], [2.0]]) != digest([[1.0, 2.0]])
    assert digest({"a": 1}) != digest({"a": 1.0})  # dtypes count


def test_bad_layouts_are_refused_naming_what_is_allowed(capsys):
    assert _layout("batched:8") == ("batched", 8)
    with pytest.raises(SystemExit):
        main(["fingerprint", "--layouts", "batch:8"])
    assert "LAYOUT:N_ENVS with LAYOUT one of dummy, subproc, multi, batched" in capsys.readouterr().err
    with pytest.raises(ValueError, match="layout: got 'fast', allowed: dummy, subproc, multi, batched"):
        trajectory_fingerprint("lane_keeping_left", "fast")


def test_the_command_prints_a_digest_per_stage_and_layout(capsys):
    assert main(["fingerprint", "--stages", "lane_keeping_right", "--layouts", "multi:2", "--steps", "5"]) == 0
    out = capsys.readouterr().out.split()
    assert out[:4] == ["lane_keeping_right", "multi", "2", "envs"] and len(out[-1]) == 16
