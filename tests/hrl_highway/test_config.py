"""The typed config loader rejects bad profiles at load, naming the file and key."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from hrl_highway.config import STAGES, available_profiles, load_config


def write(tmp_path: Path, data: dict, name: str = "profile.yaml") -> Path:
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data))
    return path


def test_shipped_profiles_load_and_cover_every_stage():
    assert {"paper", "default", "smoke"} <= set(available_profiles())
    for name in ("paper", "default", "smoke"):
        config = load_config(name)
        assert list(config.stages) == list(STAGES)
    paper = load_config("paper")
    for stage in paper.stages.values():
        assert stage.n_envs == 32
        assert stage.hyperparams["learning_rate"] == 1e-4 and stage.hyperparams["n_steps"] == 10
        assert stage.hyperparams["gamma"] == 0.99 and stage.hyperparams["ent_coef"] == 0.01
    assert paper.stages["lane_keeping_left"].env_config["lane"] == "left"
    assert paper.stages["master"].learner == "maskable_a2c"


def test_base_profile_is_deep_merged(tmp_path):
    path = write(tmp_path, {"base": "paper", "stages": {"flat": {"total_timesteps": 123, "hyperparams": {"ent_coef": 0.02}}}})
    config = load_config(path)
    assert config.stages["flat"].total_timesteps == 123
    assert config.stages["flat"].hyperparams == {"learning_rate": 1e-4, "n_steps": 10, "gamma": 0.99, "ent_coef": 0.02}
    assert config.stages["master"].total_timesteps == load_config("paper").stages["master"].total_timesteps


@pytest.mark.parametrize(
    ("stages", "message"),
    [
        ({"flat": {"total_timesteps": 10, "bogus": 1}}, r"stages\.flat.*unknown config key.*bogus"),
        ({"flat": {"total_timesteps": "many"}}, r"stages\.flat.*total_timesteps.*integer"),
        ({"flat": {"total_timesteps": 0}}, r"total_timesteps.*integer >= 1"),
        ({"flat": {"total_timesteps": 10, "vec_env": "threads"}}, r"vec_env.*'multi'"),
        ({"flat": {"total_timesteps": 10, "hyperparams": {"lr": 0.1}}}, r"hyperparams: unknown key 'lr'.*learning_rate"),
        ({"flat": {"total_timesteps": 10, "hyperparams": {"gamma": "high"}}}, r"hyperparams\.gamma"),
        ({"flat": {"total_timesteps": 10, "env_config": {"noise_scale": -1}}}, r"stages\.flat\.env_config.*noise_scale"),
        ({"lane_keeping_left": {"total_timesteps": 10, "env_config": {"lane": "right"}}}, r"env_config\.lane.*'left'"),
        ({"flat": {"total_timesteps": 10, "learner": "maskable_ppo"}}, r"only the master's learner"),
        ({"master": {"total_timesteps": 10, "learner": "dqn"}}, r"learner.*maskable_a2c"),
        ({"takeover": {"total_timesteps": 10}}, r"unknown stage.*takeover"),
    ],
)
def test_bad_values_fail_at_load_naming_file_and_key(tmp_path, stages, message):
    path = write(tmp_path, {"base": "paper", "stages": stages})
    with pytest.raises(ValueError, match=message) as error:
        load_config(path)
    assert str(path) in str(error.value)


def test_missing_stage_unknown_top_key_and_bad_yaml(tmp_path):
    with pytest.raises(ValueError, match=r"stage\(s\) \['master', 'flat'\] missing"):
        load_config(write(tmp_path, {"stages": {name: {"total_timesteps": 1} for name in list(STAGES)[:4]}}))
    with pytest.raises(ValueError, match="unknown config key.*seeds"):
        load_config(write(tmp_path, {"base": "paper", "seeds": 3}))
    bad = tmp_path / "bad.yaml"
    bad.write_text("stages: [unclosed")
    with pytest.raises(ValueError, match="not valid YAML"):
        load_config(bad)
    with pytest.raises(ValueError, match="unknown profile 'fastest'.*available"):
        load_config("fastest")
    with pytest.raises(FileNotFoundError, match="nowhere.yaml"):
        load_config(tmp_path / "nowhere.yaml")
