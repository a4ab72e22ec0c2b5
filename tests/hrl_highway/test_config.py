"""The typed config loader rejects bad profiles at load, naming the file and key."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
import yaml

from hrl_highway.config import (
    HYPERPARAM_RULES,
    STAGES,
    UniqueKeyLoader,
    _learner_parameters,
    _per_learner_parameters,
    available_profiles,
    load_config,
)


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


def test_the_default_profile_batches_the_masters_options_envs():
    stages = load_config("default").stages
    assert stages["master"].vec_env == "batched"  # the same trajectories as multi, more decisions per second
    assert {stages[name].vec_env for name in stages if name != "master"} == {"multi"}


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
        ({"flat": {"total_timesteps": 10, "vec_env": "threads"}}, r"vec_env.*'multi' \| 'batched'"),
        ({"flat": {"total_timesteps": 10, "hyperparams": {"lr": 0.1}}}, r"hyperparams: unknown key 'lr'.*learning_rate"),
        ({"flat": {"total_timesteps": 10, "hyperparams": {"gamma": "high"}}}, r"hyperparams\.gamma"),
        ({"flat": {"total_timesteps": 10, "env_config": {"noise_scale": -1}}}, r"stages\.flat\.env_config.*noise_scale"),
        ({"lane_keeping_left": {"total_timesteps": 10, "env_config": {"lane": "right"}}}, r"env_config\.lane.*'left'"),
        ({"master": {"total_timesteps": 10, "eval_env_config": {"destination_approach": -1}}},
         r"stages\.master\.eval_env_config.*destination_approach"),
        ({"master": {"total_timesteps": 10, "eval_env_config": {"bogus": 1}}}, r"stages\.master\.eval_env_config.*bogus"),
        ({"flat": {"total_timesteps": 10, "eval_env_config": [1]}}, r"stages\.flat.*eval_env_config.*mapping"),
        ({"flat": {"total_timesteps": 10, "learner": "maskable_ppo"}},
         r"stages\.flat\.learner: got 'maskable_ppo', allowed for this stage: 'maneuver_a2c' \| 'ppo'"),
        ({"lane_keeping_left": {"total_timesteps": 10, "learner": "ppo"}}, r"allowed for this stage: 'maneuver_a2c'$"),
        ({"flat": {"total_timesteps": 10, "learner": "ppo", "env_config": {"observation": "pair"}}},
         r"stages\.flat\.env_config\.observation: got 'pair', allowed: 'single'"),
        ({"flat": {"total_timesteps": 10, "hyperparams": {"learning_rate": "lin_fast"}}},
         r"hyperparams\.learning_rate: got 'lin_fast', allowed: a finite number > 0, or 'lin_<rate>'"),
        ({"flat": {"total_timesteps": 10, "hyperparams": {"learning_rate": "lin_-1.0"}}}, r"learning_rate.*lin_<rate>"),
        ({"lane_keeping_left": {"total_timesteps": 10, "hyperparams": {"longitudinal_kwargs": {"ent_coef": "lin_x"}}}},
         r"longitudinal_kwargs\.ent_coef: got 'lin_x', allowed: a finite number >= 0, or 'lin_<weight>'"),
        ({"flat": {"total_timesteps": 10, "learner": "ppo", "hyperparams": {"ent_coef": "lin_0.01"}}},
         r"hyperparams\.ent_coef: got 'lin_0\.01', allowed for ppo: a finite number >= 0 \(an entropy schedule only "
         r"for maneuver_a2c\)"),
        ({"master": {"total_timesteps": 10, "hyperparams": {"ent_coef": "lin_0.01"}}}, r"entropy schedule only for"),
        ({"master": {"total_timesteps": 10, "learner": "dqn"}}, r"learner.*maskable_a2c"),
        ({"takeover": {"total_timesteps": 10}}, r"unknown stage.*takeover"),
        ({"lane_keeping_left": {"total_timesteps": 10, "select_max_offset": 0}}, r"select_max_offset.*> 0"),
        ({"lane_keeping_left": {"total_timesteps": 10, "select_min_speed": -1}}, r"select_min_speed.*> 0"),
        ({"lane_keeping_left": {"total_timesteps": 10, "select_max_over_limit": 1.5}},
         r"select_max_over_limit: got 1\.5, allowed: .*<= 1"),
        ({"lane_keeping_right": {"total_timesteps": 10, "select_max_speed_up": -2.0}},
         r"stages\.lane_keeping_right\.select_max_speed_up: got -2\.0, allowed: .*>= 0"),
        ({"lane_keeping_right": {"total_timesteps": 10, "select_max_speed_up": "2 km/h"}},
         r"select_max_speed_up: got '2 km/h', allowed"),
        ({"lane_change_left": {"total_timesteps": 10, "select_max_offset": 0.3}},
         r"stages\.lane_change_left\.select_max_offset: got 0\.3, allowed: null \(only a stage driving in a lane"),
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


# ---------------------------------------------------------------------- hyperparameters
def stage_with(name: str, hyperparams, **section) -> dict:
    return {"base": "paper", "stages": {name: {"total_timesteps": 10, "hyperparams": hyperparams, **section}}}


PPO = {"learner": "maskable_ppo"}


@pytest.mark.parametrize(
    ("stage", "hyperparams", "section", "key", "given"),
    [
        ("flat", {"learning_rate": float("nan")}, {}, "learning_rate", "nan"),
        ("flat", {"learning_rate": -1.0e-4}, {}, "learning_rate", "-0.0001"),
        ("flat", {"learning_rate": 0.0}, {}, "learning_rate", "0.0"),
        ("flat", {"learning_rate": float("inf")}, {}, "learning_rate", "inf"),
        ("flat", {"n_steps": -5}, {}, "n_steps", "-5"),
        ("flat", {"n_steps": 10.0}, {}, "n_steps", "10.0"),
        ("flat", {"n_steps": True}, {}, "n_steps", "True"),
        ("flat", {"gamma": 1.5}, {}, "gamma", "1.5"),
        ("flat", {"gamma": float("nan")}, {}, "gamma", "nan"),
        ("flat", {"gae_lambda": -0.1}, {}, "gae_lambda", "-0.1"),
        ("flat", {"ent_coef": -0.01}, {}, "ent_coef", "-0.01"),
        ("flat", {"vf_coef": float("inf")}, {}, "vf_coef", "inf"),
        ("flat", {"max_grad_norm": 0.0}, {}, "max_grad_norm", "0.0"),
        ("flat", {"max_grad_norm": float("nan")}, {}, "max_grad_norm", "nan"),
        ("flat", {"rms_prop_eps": 0.0}, {}, "rms_prop_eps", "0.0"),
        ("flat", {"use_rms_prop": 1}, {}, "use_rms_prop", "1"),
        ("flat", {"normalize_advantage": "yes"}, {}, "normalize_advantage", "'yes'"),
        ("flat", {"policy_kwargs": 12}, {}, "policy_kwargs", "12"),
        ("flat", {"torch_threads": 0}, {}, "torch_threads", "0"),
        ("flat", {"n_workers": 1.5}, {}, "n_workers", "1.5"),
        ("flat", {"stats_window_size": 0}, {}, "stats_window_size", "0"),
        ("flat", {"monitor_wrapper": "no"}, {}, "monitor_wrapper", "'no'"),
        ("flat", {"lateral_kwargs": [1]}, {}, "lateral_kwargs", r"\[1\]"),
        ("flat", {"longitudinal_kwargs": {"ent_coef": float("nan")}}, {}, "longitudinal_kwargs.ent_coef", "nan"),
        ("flat", {"lateral_kwargs": {"policy_kwargs": [256]}}, {}, "lateral_kwargs.policy_kwargs", r"\[256\]"),
        ("master", {"rms_prop_eps": -1.0}, {}, "rms_prop_eps", "-1.0"),
        ("master", {"option_steps_key": ""}, {}, "option_steps_key", "''"),
        ("master", {"rollout_buffer_class": "RolloutBuffer"}, {}, "rollout_buffer_class", "'RolloutBuffer'"),
        ("master", {"rollout_buffer_kwargs": 3}, {}, "rollout_buffer_kwargs", "3"),
        ("master", {"n_steps": 0}, PPO, "n_steps", "0"),
        ("master", {"batch_size": 0}, PPO, "batch_size", "0"),
        ("master", {"batch_size": 64.0}, PPO, "batch_size", "64.0"),
        ("master", {"n_epochs": -1}, PPO, "n_epochs", "-1"),
        ("master", {"clip_range": 0.0}, PPO, "clip_range", "0.0"),
        ("master", {"clip_range_vf": float("nan")}, PPO, "clip_range_vf", "nan"),
        ("master", {"target_kl": -0.01}, PPO, "target_kl", "-0.01"),
        ("master", {"gamma": 0.0}, {}, "gamma", "0.0"),  # the options env's gamma too: (0, 1]
    ],
)
def test_bad_hyperparameters_fail_at_load_naming_file_key_value_and_what_is_allowed(
    tmp_path, stage, hyperparams, section, key, given
):
    path = write(tmp_path, stage_with(stage, hyperparams, **section))
    with pytest.raises(ValueError, match=rf"stages\.{stage}\.hyperparams\.{re.escape(key)}: .*got {given}, allowed: "):
        load_config(path)


def test_learning_rate_written_as_yaml_string_gets_a_hint(tmp_path):
    path = tmp_path / "profile.yaml"
    path.write_text("base: paper\nstages:\n  flat: {total_timesteps: 10, hyperparams: {learning_rate: 1e-4}}\n")
    with pytest.raises(ValueError, match=r"learning_rate: got '1e-4', allowed: a finite number > 0.*YAML reads 1e-4 as a string.*1\.0e-4"):
        load_config(path)


@pytest.mark.parametrize(
    ("stage", "hyperparams", "section"),
    [
        ("flat", {"max_grad_norm": float("inf")}, {}),  # no gradient clipping
        ("flat", {"gamma": 0.0, "gae_lambda": 1.0, "ent_coef": 0.0, "vf_coef": 0.0}, {}),
        ("flat", {"policy_kwargs": None, "torch_threads": None, "n_workers": 2, "monitor_wrapper": False}, {}),
        ("flat", {"lateral_kwargs": {"learning_rate": 3.0e-4, "policy_kwargs": {"net_arch": [64]}}}, {}),
        ("flat", None, {}),
        ("master", {"option_steps_key": "steps", "rollout_buffer_class": None}, {}),
        ("master", {"clip_range_vf": None, "target_kl": 0.02, "batch_size": 1, "n_epochs": 1}, PPO),
    ],
)
def test_good_hyperparameters_load(tmp_path, stage, hyperparams, section):
    config = load_config(write(tmp_path, stage_with(stage, hyperparams, **section)))
    assert dict(hyperparams or {}).items() <= config.stages[stage].hyperparams.items()


@pytest.mark.parametrize("learner", ["maneuver_a2c", "maskable_a2c", "maskable_ppo"])
def test_every_learner_argument_has_a_rule(learner):
    """A new constructor argument (an SB3 update) must get its rule in the table, not just a type check."""
    assert sorted(set(_learner_parameters(learner)) - set(HYPERPARAM_RULES)) == []
    assert sorted(set(_per_learner_parameters()) - set(HYPERPARAM_RULES)) == []


@pytest.mark.parametrize("key", ["env_config", "hyperparams"])
@pytest.mark.parametrize("value", [[1, 2], "fast", 3, False])
def test_env_config_and_hyperparams_must_be_mappings(tmp_path, key, value):
    path = write(tmp_path, {"base": "paper", "stages": {"flat": {"total_timesteps": 10, key: value}}})
    with pytest.raises(ValueError, match=rf"stages\.flat\.{key}: got {re.escape(repr(value))}, allowed: .*a mapping"):
        load_config(path)


# ---------------------------------------------------------------------- duplicate keys
@pytest.mark.parametrize(
    ("text", "key_path", "line", "first_line"),
    [
        ("base: paper\nseed: 1\nseed: 2\n", "seed", 3, 2),
        ("base: paper\nstages:\n  flat: {total_timesteps: 10}\n  flat: {total_timesteps: 20}\n", "stages.flat", 4, 3),
        (
            "base: paper\nstages:\n  flat:\n    total_timesteps: 10\n    hyperparams:\n      n_steps: 5\n"
            "      gamma: 0.9\n      n_steps: 6\n",
            "stages.flat.hyperparams.n_steps",
            8,
            6,
        ),
        ("base: paper\nstages:\n  flat: {total_timesteps: 10, env_config: {duration: 5, duration: 6}}\n",
         "stages.flat.env_config.duration", 3, 3),
    ],
)
def test_duplicate_keys_fail_at_load_naming_file_key_and_line(tmp_path, text, key_path, line, first_line):
    path = tmp_path / "profile.yaml"
    path.write_text(text)
    with pytest.raises(ValueError, match=rf"{re.escape(key_path)}: given again at line {line} \(first at line "
                                         rf"{first_line}\)") as error:
        load_config(path)
    assert str(path) in str(error.value)


def test_unique_key_loader_keeps_merge_overrides_and_leaves_safe_load_alone():
    text = "a: &x {b: 1, c: 2}\nd:\n  <<: *x\n  b: 3\n"
    assert yaml.load(text, Loader=UniqueKeyLoader) == {"a": {"b": 1, "c": 2}, "d": {"b": 3, "c": 2}}
    assert yaml.safe_load("a: 1\na: 2\n") == {"a": 2}  # the global loader is unchanged


# ---------------------------------------------------------------------- every error names the file
@pytest.mark.parametrize(
    ("content", "message"),
    [
        (b"stages: {flat: \xff\xfe", r"not valid YAML: .*profile\.yaml"),  # undecodable bytes (a damaged file)
        (b"base: paper\nstages:\n  flat: {total_timesteps: 10", r"not valid YAML"),  # truncated
        (b"- 1\n- 2\n", r"got \[1, 2\], allowed: a mapping at the top level"),
        (b"base: paper\n1: 2\nx: 3\n", r"unknown config key\(s\) \[1, 'x'\]"),  # used to be a TypeError
        (b"base: paper\nstages: {flat: {total_timesteps: 10}, 7: {}, extra: {}}\n", r"unknown stage\(s\) \[7, 'extra'\]"),
        (b"base: fastest\n", r"key 'base': unknown profile 'fastest'"),
        (b"base: paper\nstages: [1]\n", r"stages: got \[1\], allowed: a mapping keyed by stage"),
    ],
)
def test_every_load_error_is_a_value_error_naming_the_file(tmp_path, content, message):
    path = tmp_path / "profile.yaml"
    path.write_bytes(content)
    with pytest.raises(ValueError, match=message) as error:
        load_config(path)
    assert str(error.value).startswith(f"config {path}: ") and "\n" not in str(error.value)


def test_missing_base_file_is_file_not_found_naming_the_profile(tmp_path):
    path = write(tmp_path, {"base": str(tmp_path / "gone.yaml")})
    with pytest.raises(FileNotFoundError, match=rf"config {re.escape(str(path))}: key 'base': .*gone\.yaml"):
        load_config(path)


# ---------------------------------------------------------------------- overrides (--set, --seed)
def test_overrides_and_seed_reach_the_stages_and_are_recorded():
    overrides = ["master.total_timesteps=1000", "master.env_config.mask=safe", "flat.hyperparams.gamma=0.995",
                 "flat.env_config.destination_distance=[150.0, 200.0]", "master.learner=maskable_ppo"]
    config = load_config("smoke", overrides=overrides, seed=7)
    smoke = load_config("smoke")
    master, flat = config.stages["master"], config.stages["flat"]
    assert config.seed == 7 != smoke.seed and config.overrides == tuple(overrides)
    assert master.total_timesteps == 1000 and master.learner == "maskable_ppo"
    assert master.env_config == {**smoke.stages["master"].env_config, "mask": "safe"}  # one entry set, the rest kept
    assert flat.hyperparams == {**smoke.stages["flat"].hyperparams, "gamma": 0.995}
    assert flat.env_config["destination_distance"] == [150.0, 200.0]
    assert config.stages["lane_keeping_left"] == smoke.stages["lane_keeping_left"]
    assert smoke.overrides == ()


def test_an_override_of_a_mapping_replaces_it_and_later_overrides_win():
    config = load_config("smoke", overrides=["master.env_config={mask: safe}", "flat.n_envs=3", "flat.n_envs=4"])
    assert config.stages["master"].env_config == {"mask": "safe"}
    assert config.stages["flat"].n_envs == 4


def error_after_label(error: pytest.ExceptionInfo) -> str:
    """The message without its ``config <file>[ with ...]: `` label."""
    return str(error.value).split(": ", 1)[1]


@pytest.mark.parametrize(
    ("override", "stages"),
    [
        ("master.total_timesteps=many", {"master": {"total_timesteps": "many"}}),
        ("master.total_timesteps=0", {"master": {"total_timesteps": 0}}),
        ("master.bogus=1", {"master": {"total_timesteps": 40, "bogus": 1}}),
        ("master.vec_env=threads", {"master": {"total_timesteps": 40, "vec_env": "threads"}}),
        ("flat.hyperparams.gamma=1.5", {"flat": {"total_timesteps": 320, "hyperparams": {"gamma": 1.5}}}),
        ("flat.hyperparams.learning_rate=1e-4", {"flat": {"total_timesteps": 320, "hyperparams": {"learning_rate": "1e-4"}}}),
        ("flat.hyperparams.lr=0.1", {"flat": {"total_timesteps": 320, "hyperparams": {"lr": 0.1}}}),
        ("master.env_config.mask=everything", {"master": {"total_timesteps": 40, "env_config": {"mask": "everything"}}}),
        ("master.env_config.bogus=1", {"master": {"total_timesteps": 40, "env_config": {"bogus": 1}}}),
        ("flat.learner=maskable_ppo", {"flat": {"total_timesteps": 320, "learner": "maskable_ppo"}}),
    ],
)
def test_a_bad_override_fails_at_load_like_the_same_value_in_a_profile(tmp_path, override, stages):
    with pytest.raises(ValueError) as from_override:
        load_config("smoke", overrides=[override])
    message = str(from_override.value)
    assert message.startswith("config ") and f"smoke.yaml with --set {override}: " in message  # file and override named
    with pytest.raises(ValueError) as from_profile:
        load_config(write(tmp_path, {"base": "smoke", "stages": stages}))
    assert error_after_label(from_override) == error_after_label(from_profile)  # the same key path and rule


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("master.total_timesteps", r"--set 'master\.total_timesteps': no '=' in it; allowed: STAGE\.KEY=VALUE"),
        ("total_timesteps=5", r"--set 'total_timesteps=5': 'total_timesteps' is not STAGE\.KEY"),
        ("master..mask=safe", r"'master\.\.mask' is not STAGE\.KEY"),
        ("takeover.total_timesteps=5", r"unknown stage 'takeover'; allowed: \['lane_keeping_left'"),
        ("master.env_config.destination_distance=[150.0,", r"the value '\[150\.0,' is not valid YAML"),
        ("master.env_config={mask: safe, mask: lanes}", r"is not valid YAML: duplicate key 'mask'"),
        ("master.total_timesteps.steps=5", r"stages\.master\.total_timesteps: got 40, allowed: a mapping \(--set"),
    ],
)
def test_a_malformed_override_fails_at_load_naming_it(override, message):
    with pytest.raises(ValueError, match=message):
        load_config("smoke", overrides=[override])


def test_a_bad_seed_fails_at_load_naming_it():
    with pytest.raises(ValueError, match=r"with --seed -1: seed: got -1, allowed: an integer >= 0"):
        load_config("smoke", seed=-1)
    with pytest.raises(TypeError, match="a sequence of STAGE.KEY=VALUE strings"):
        load_config("smoke", overrides="master.total_timesteps=10")


def test_eval_env_config_is_evaluated_with_and_not_trained_with(tmp_path):
    from hrl_highway.agents.policy_store import pretrained_folder
    from hrl_highway.pipeline import stage_env_config

    path = write(tmp_path, {"base": "paper", "stages": {"master": {
        "total_timesteps": 10, "env_config": {"mask": "safe", "destination_approach": 450.0},
        "eval_env_config": {"destination_approach": 600.0}}}})
    master = load_config(path).stages["master"]
    assert master.eval_env_config == {"destination_approach": 600.0}
    trained = stage_env_config(master, pretrained_folder())  # a run folder with the maneuvers
    evaluated = stage_env_config(master, pretrained_folder(), evaluation=True)
    assert trained["destination_approach"] == 450.0 and evaluated["destination_approach"] == 600.0
    assert trained["mask"] == evaluated["mask"] == "safe"
    apart = ("destination_approach", "maneuver_policies")  # the policies: loaded twice, of the same networks
    assert {k: v for k, v in evaluated.items() if k not in apart} == {k: v for k, v in trained.items() if k not in apart}
    assert {stage: networks.batch_key for stage, networks in evaluated["maneuver_policies"].items()} == {
        stage: networks.batch_key for stage, networks in trained["maneuver_policies"].items()}
    assert load_config("default").stages["master"].eval_env_config == {}  # no profile uses it yet
