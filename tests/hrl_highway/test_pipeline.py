"""The pipeline end to end on the smoke profile: stage folders, skipping, prerequisites, resuming."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch as th
import yaml
from stable_baselines3 import A2C
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.save_util import load_from_zip_file

import hrl_highway
import hrl_highway.envs  # noqa: F401
from hrl_highway.agents import MaskableA2C, NumpyPolicy
from hrl_highway.cli import main
from hrl_highway.config import STAGES, load_config
from hrl_highway.failures import FAILURES
from hrl_highway.pipeline import learn_stage, summary_table, weights_digest
from hrl_highway.run_folder import KILL_VARIABLE, RunFolderLock, is_temporary
from hrl_highway.shipping import export_run


def test_every_stage_folder_has_its_record(smoke_run, capsys):
    for stage in STAGES:
        folder = smoke_run / stage
        done = json.loads((folder / "done.json").read_text())
        assert done["stage"] == stage and done["timesteps"] >= 1
        assert done["evaluation"]["episodes"] == 2.0
        resolved = yaml.safe_load((folder / "config.yaml").read_text())
        assert resolved["profile"] == "smoke" and resolved["stage"]["name"] == stage
        assert resolved["source"] == "configs/smoke.yaml"  # no path of the machine that trained it
        assert "train-all" in (folder / "command.txt").read_text()
        assert (folder / "git_revision.txt").read_text().strip()
        assert any((folder / "tensorboard").rglob("events.out.tfevents.*"))
        assert json.loads((folder / "evaluation.json").read_text()) == done["evaluation"]


def test_maneuver_models_open_with_plain_a2c_and_master_with_maskable_a2c(smoke_run):
    env = gym.make("hrl_highway/LaneChangeLeft-v0")
    obs, _ = env.reset(seed=0)
    for role in ("lateral", "longitudinal"):
        model = A2C.load(smoke_run / "lane_change_left" / f"{role}.zip", device="cpu")
        action, _ = model.predict(obs[role], deterministic=True)
        assert 0 <= int(action) < 9
    master = MaskableA2C.load(smoke_run / "master" / "master.zip", device="cpu")
    action, _ = master.predict(np.zeros(26, dtype=np.float32), action_masks=np.array([True, False, False]))
    assert int(action) == 0


def stage_tensorboard(folder):
    """A stage's TensorBoard log, read with TensorBoard's reader: the scalars by tag, the settings of its HParams
    session and the metrics its HParams experiment names."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator
    from tensorboard.plugins.hparams.plugin_data_pb2 import HParamsPluginData

    (events,) = {path.parent for path in (folder / "tensorboard").rglob("events.out.tfevents.*")}
    accumulator = EventAccumulator(str(events), size_guidance={"scalars": 0})
    accumulator.Reload()
    scalars = {tag: accumulator.Scalars(tag) for tag in accumulator.Tags()["scalars"]}
    content = accumulator.PluginTagToContent("hparams")
    session = HParamsPluginData.FromString(content["_hparams_/session_start_info"]).session_start_info
    hparams = {name: getattr(value, value.WhichOneof("kind")) for name, value in session.hparams.items()}
    experiment = HParamsPluginData.FromString(content["_hparams_/experiment"]).experiment
    return scalars, hparams, [metric.name.tag for metric in experiment.metric_infos]


ROLE_KEYS = {f"{role}/{key}" for role in ("lateral", "longitudinal") for key in (
    "train/policy_loss", "train/value_loss", "train/entropy_loss", "train/explained_variance", "train/learning_rate",
    "ep_rew_mean")}
DRIVING_KEYS = {"rollout/ep_rew_mean", "rollout/ep_len_mean", "rollout/crash_rate", "rollout/lane_departure_rate",
                "rollout/mean_speed_kmh", *(f"rollout/collision_{kind}_rate" for kind in ("rear_end", "side")), "time/fps"}
TASK_KEYS = {"rollout/reached_destination_rate", "rollout/lane_changes_per_task", "rollout/high_speed_lane_share",
             *(f"rollout/failure_{name}_rate" for name in FAILURES)}
EVAL_KEYS = {f"eval/{key}" for key in ("mean_return", "mean_length", "mean_duration_s", "mean_speed_kmh", "crash_rate",
                                       "lane_departure_rate")}
#: the keys of each stage of the smoke run (model selection on lane_keeping_left and the master)
STAGE_KEYS = {
    "lane_keeping_left": ROLE_KEYS | DRIVING_KEYS | EVAL_KEYS,
    "lane_keeping_right": ROLE_KEYS | DRIVING_KEYS,
    "lane_change_right": ROLE_KEYS | DRIVING_KEYS | {"rollout/lane_change_success_rate"},
    "lane_change_left": ROLE_KEYS | DRIVING_KEYS | {"rollout/courteous_lane_change_success_rate"},
    "master": {"train/policy_loss", "train/value_loss", "train/entropy_loss"} | DRIVING_KEYS | TASK_KEYS | EVAL_KEYS
    | {"eval/reached_destination_rate"},
    "flat": ROLE_KEYS | DRIVING_KEYS | TASK_KEYS,
}


def test_every_stage_logs_its_keys_and_settings_to_tensorboard(smoke_run):
    config = load_config("smoke")
    for stage, expected in STAGE_KEYS.items():
        scalars, hparams, metrics = stage_tensorboard(smoke_run / stage)
        assert expected <= set(scalars), f"{stage}: missing {sorted(expected - set(scalars))}"
        # SB3's groups stay recognisable: a learner's keys are under its role, and nothing is outside the groups
        for tag in scalars:
            group, rest = tag.split("/", 1)
            assert group in ("rollout", "train", "time", "eval", "lateral", "longitudinal"), tag
            if group in ("lateral", "longitudinal"):
                assert rest.startswith("train/") or rest == "ep_rew_mean", tag
        settings = config.stages[stage]
        assert hparams["stage"] == stage and hparams["seed"] == config.seed and hparams["profile"] == "smoke"
        assert hparams["total_timesteps"] == settings.total_timesteps and hparams["learner"] == settings.learner
        assert hparams["hyperparams.gamma"] == pytest.approx(settings.hyperparams["gamma"])
        assert hparams["hyperparams.n_steps"] == settings.hyperparams["n_steps"]
        assert metrics and set(metrics) <= set(scalars), f"{stage}: HParams metrics {metrics} not all logged"


def test_selection_evaluations_are_logged_at_their_steps_under_one_name(smoke_run):
    for stage in ("lane_keeping_left", "master"):
        folder = smoke_run / stage
        history = json.loads((folder / "selection.json").read_text())["history"]
        scalars, _, _ = stage_tensorboard(folder)
        for key in ("mean_return", "crash_rate", "mean_speed_kmh"):
            logged = [(event.step, event.value) for event in scalars[f"eval/{key}"]]
            assert logged == [(entry["step"], pytest.approx(entry[key], rel=1e-6)) for entry in history]
        assert not [entry for entry in history if "crashed_rate" in entry]
        done = json.loads((folder / "done.json").read_text())
        assert "crash_rate" in done["evaluation"] and "crashed_rate" not in done["evaluation"]


def test_summary_table_reads_records_written_before_the_renaming():
    shipped = json.loads((Path(hrl_highway.__file__).parent / "pretrained" / "flat" / "done.json").read_text())
    evaluation = {k: v for k, v in shipped["evaluation"].items() if k not in ("crash_rate", "crashed_rate")}
    old = {**shipped, "evaluation": {**evaluation, "crashed_rate": 0.1}}  # a record with the old name
    header, row = summary_table({"flat": old}, width=200).splitlines()[:2]
    end = header.index(" crash ") + len(" crash")  # the column's cells are right-aligned under its name
    assert row[:end].split()[-1] == "10%"


def test_finished_stages_are_skipped(smoke_run, capsys):
    before = {stage: (smoke_run / stage / "done.json").stat().st_mtime_ns for stage in STAGES}
    started = time.time()
    assert main(["train-all", "--profile", "smoke", "--run-dir", str(smoke_run), "--no-progress"]) == 0
    assert time.time() - started < 10
    assert {stage: (smoke_run / stage / "done.json").stat().st_mtime_ns for stage in STAGES} == before
    table = capsys.readouterr().out
    assert all(stage in table for stage in STAGES)


def test_forced_stage_keeps_the_old_folder(smoke_run):
    assert main(["train", "flat", "--profile", "smoke", "--run-dir", str(smoke_run), "--force", "--no-progress"]) == 0
    assert list(smoke_run.glob("flat.replaced-*/done.json"))
    assert (smoke_run / "flat" / "done.json").is_file()


def test_missing_prerequisite_fails_at_once_naming_stage_and_command(tmp_path, capsys):
    assert main(["train", "lane_change_left", "--profile", "smoke", "--run-dir", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "lane_keeping_left" in err and "hrl-highway train lane_keeping_left" in err
    assert not (tmp_path / "lane_change_left" / "done.json").exists()


def test_learn_stage_refuses_a_stage_with_model_selection(tmp_path):
    """``learn_stage`` trains on the stage's own env config, so it has no run folder's networks to select with."""
    config = load_config("smoke")
    stage = config.stages["lane_keeping_left"]
    assert stage.select_freq, "the smoke profile's stage should select models for this test"
    with pytest.raises(ValueError, match="select_freq"):
        learn_stage(stage, config, tmp_path)
    assert not list(tmp_path.iterdir())


# ---------------------------------------------------------------------- kill and resume
# A stage killed at chosen points (HRL_HIGHWAY_KILL_AT, never a timer) and resumed must end as if the kill
# had not happened: its model selection holds exactly one evaluation per multiple of select_freq (and the
# final model), each of the weights of the run that finished, never an entry of the discarded branch.
RESUME_STAGE = "lane_keeping_left"
RESUME_PROFILE = {"base": "smoke", "stages": {RESUME_STAGE: {
    "total_timesteps": 1200, "checkpoint_freq": 400, "select_freq": 160}}}  # rollouts of 2 envs x 10 steps
SELECTION_STEPS = [160, 320, 480, 640, 800, 960, 1120, 1200]


def run_resume_stage(tmp_path, kill_at: str | None = None) -> subprocess.CompletedProcess:
    """``hrl-highway train lane_keeping_left`` in a subprocess, SIGKILLed at ``kill_at`` if given."""
    profile = tmp_path / "resume.yaml"
    profile.write_text(yaml.safe_dump(RESUME_PROFILE))
    env = {k: v for k, v in os.environ.items() if k != KILL_VARIABLE}
    if kill_at:
        env[KILL_VARIABLE] = kill_at
    command = [sys.executable, "-m", "hrl_highway.cli", "train", RESUME_STAGE, "--profile", str(profile),
               "--run-dir", str(tmp_path / "runs"), "--no-progress"]
    result = subprocess.run(command, capture_output=True, text=True, timeout=300, env=env)
    if kill_at:
        assert result.returncode == -signal.SIGKILL, f"not killed at {kill_at}: {result.returncode} {result.stderr}"
    else:
        assert result.returncode == 0, result.stderr
    return result


def pair_digest(folder) -> str:
    return weights_digest(*(A2C.load(folder / f"{role}.zip", device="cpu") for role in ("lateral", "longitudinal")))


def selection_of(folder) -> dict:
    return json.loads((folder / "selection.json").read_text())


def assert_stage_consistent(run_dir) -> dict:
    """The finished stage's selection, best model, checkpoints and record all describe one run."""
    folder = run_dir / RESUME_STAGE
    done = json.loads((folder / "done.json").read_text())
    selection = selection_of(folder)
    history = selection["history"]
    assert [entry["step"] for entry in history] == SELECTION_STEPS  # absolute cadence, nothing stale, final included
    assert selection["best"] == max(history, key=lambda entry: entry["mean_return"])
    assert done["selected_step"] == selection["best"]["step"] and done["timesteps"] == 1200
    assert pair_digest(folder) == pair_digest(folder / "best") == selection["best"]["weights"] == done["weights"]
    weights = {entry["step"]: entry["weights"] for entry in history}
    kept = sorted((folder / "checkpoints").glob("step_*"), key=lambda p: int(p.name.split("_")[1]))
    assert [p.name for p in kept] == ["step_800", "step_1200"]
    for checkpoint in kept:  # one step number, one model: the checkpoint holds the weights evaluated at its step
        record = json.loads((checkpoint / "checkpoint.json").read_text())
        assert pair_digest(checkpoint) == record["weights"] == weights[record["step"]]
        assert record["selection"]["history"] == [e for e in history if e["step"] <= record["step"]]
    assert not [p for p in run_dir.rglob(".*") if is_temporary(p.name)]  # temporaries of the killed runs are gone
    return done


def test_kill_between_an_evaluation_and_the_next_checkpoint_drops_the_discarded_evaluation(tmp_path):
    run_resume_stage(tmp_path, kill_at="evaluation:480")
    folder = tmp_path / "runs" / RESUME_STAGE
    assert not (folder / "done.json").exists() and not (folder / "lateral.zip").exists()
    assert [p.name for p in (folder / "checkpoints").glob("step_*")] == ["step_400"]
    stale = selection_of(folder)["history"]
    assert [entry["step"] for entry in stale] == [160, 320, 480]  # 480 is past the checkpoint the run resumes from
    run_resume_stage(tmp_path)
    done = assert_stage_consistent(tmp_path / "runs")
    assert done["resumed_from"] == "checkpoints/step_400"
    resumed = {entry["step"]: entry["weights"] for entry in selection_of(folder)["history"]}
    assert resumed[160] == stale[0]["weights"] and resumed[320] == stale[1]["weights"]  # kept from the checkpoint
    assert resumed[480] != stale[2]["weights"]  # evaluated again, on the resumed run's weights


def test_kill_during_the_best_model_swap_then_resume(tmp_path):
    run_resume_stage(tmp_path, kill_at="folder_swap:best_160")  # the first evaluation installs the first best/
    folder = tmp_path / "runs" / RESUME_STAGE
    assert not (folder / "best").exists() and list(folder.glob(".tmp_best_*"))
    run_resume_stage(tmp_path)
    done = assert_stage_consistent(tmp_path / "runs")
    assert done["resumed_from"] is None  # killed before the first checkpoint: the stage started again


def test_two_kills_in_a_row_one_inside_the_restore_of_best(tmp_path):
    run_resume_stage(tmp_path, kill_at="checkpoint:400")
    folder = tmp_path / "runs" / RESUME_STAGE
    assert [entry["step"] for entry in selection_of(folder)["history"]] == [160, 320]
    # the resumed run dies while it puts the checkpoint's best/ back: the old one aside, the new one not in
    run_resume_stage(tmp_path, kill_at="folder_swap:best")
    assert not (folder / "best").exists() and list(folder.glob(".old_best_*"))
    run_resume_stage(tmp_path, kill_at="evaluation:960")
    assert [entry["step"] for entry in selection_of(folder)["history"]] == [160, 320, 480, 640, 800, 960]
    run_resume_stage(tmp_path)
    done = assert_stage_consistent(tmp_path / "runs")
    assert done["resumed_from"] == "checkpoints/step_800"


def test_a_second_writer_refuses_at_once_naming_the_holder(tmp_path):
    run_dir = tmp_path / "runs"
    with RunFolderLock(run_dir, "the test"):
        started = time.time()
        result = subprocess.run([sys.executable, "-m", "hrl_highway.cli", "train", "lane_keeping_left", "--profile",
                                 "smoke", "--run-dir", str(run_dir), "--no-progress"],
                                capture_output=True, text=True, timeout=120)
        assert result.returncode == 2
        assert f"run folder {run_dir} is locked by process {os.getpid()} (the test)" in result.stderr
        assert "Traceback" not in result.stderr and time.time() - started < 60
        assert not (run_dir / "lane_keeping_left").exists()
    assert main(["train", "lane_keeping_left", "--profile", "smoke", "--run-dir", str(run_dir), "--no-progress"]) == 0


def test_run_dir_that_is_a_file_is_one_line_error(tmp_path, capsys):
    path = tmp_path / "runs"
    path.write_text("not a folder")
    assert main(["train-all", "--profile", "smoke", "--run-dir", str(path), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"--run-dir {path} is a file" in err
    assert path.read_text() == "not a folder"


def test_model_selection_keeps_the_best_evaluated_model(smoke_run):
    for stage, load in (("lane_keeping_left", lambda f: A2C.load(f / "lateral.zip", device="cpu")),
                        ("master", lambda f: MaskableA2C.load(f / "master.zip", device="cpu"))):
        folder = smoke_run / stage
        selection = json.loads((folder / "selection.json").read_text())
        done = json.loads((folder / "done.json").read_text())
        steps = [entry["step"] for entry in selection["history"]]
        assert steps[-1] == done["timesteps"] and len(steps) >= 2  # periodic evaluations and the final model
        best = max(selection["history"], key=lambda entry: entry["mean_return"])
        assert selection["best"]["mean_return"] == best["mean_return"]
        assert done["selected_step"] == selection["best"]["step"] == load(folder).num_timesteps
    done = json.loads((smoke_run / "lane_keeping_right" / "done.json").read_text())
    assert done["selected_step"] == done["timesteps"]  # no selection configured: the last model
    assert not (smoke_run / "lane_keeping_right" / "selection.json").exists()


def test_maskable_ppo_is_selectable_as_the_master_learner(smoke_run, tmp_path):
    from sb3_contrib import MaskablePPO

    run_dir = tmp_path / "runs"
    for stage in ("lane_keeping_left", "lane_keeping_right", "lane_change_left", "lane_change_right"):
        shutil.copytree(smoke_run / stage, run_dir / stage)
    profile = tmp_path / "ppo.yaml"
    profile.write_text(yaml.safe_dump({"base": "smoke", "stages": {"master": {
        "learner": "maskable_ppo", "hyperparams": {"n_steps": 16, "batch_size": 16, "n_epochs": 1}}}}))
    assert main(["train", "master", "--profile", str(profile), "--run-dir", str(run_dir), "--no-progress"]) == 0
    model = MaskablePPO.load(run_dir / "master" / "master.zip", device="cpu")
    done = json.loads((run_dir / "master" / "done.json").read_text())
    assert done["timesteps"] >= 40 and model.num_timesteps == done["selected_step"] >= 16
    scalars, hparams, metrics = stage_tensorboard(run_dir / "master")
    expected = {"train/approx_kl", "train/clip_fraction", "train/value_loss"} | DRIVING_KEYS | TASK_KEYS | EVAL_KEYS
    assert expected <= set(scalars) and set(metrics) <= set(scalars)
    assert hparams["learner"] == "maskable_ppo" and hparams["hyperparams.batch_size"] == 16
    assert hparams["hyperparams.clip_range"] == pytest.approx(0.2)  # MaskablePPO's default, not in the profile
    # shipped as a MaskableA2C file of the same policy network: the same masked actions
    shutil.copytree(smoke_run / "flat", run_dir / "flat")
    shipped_dir = export_run(run_dir, tmp_path / "pretrained")
    shipped = MaskableA2C.load(shipped_dir / "master" / "master.zip", device="cpu")
    assert type(shipped) is MaskableA2C and shipped.gamma == model.gamma
    data, _, _ = load_from_zip_file(shipped_dir / "master" / "master.zip", device="cpu")
    assert not {"clip_range", "n_epochs", "batch_size"} & set(data)  # an A2C file, not a renamed PPO one
    rng = np.random.default_rng(0)
    obs = rng.uniform(-1.0, 1.0, size=(64, 26)).astype(np.float32)
    masks = np.stack([np.ones(64, bool), rng.random(64) < 0.5, rng.random(64) < 0.5], axis=1)
    trained_logits = model.policy.get_distribution(th.as_tensor(obs)).distribution.logits.detach().numpy()
    model.policy.half().float()  # the shipped weights are the trained ones rounded to float16
    np.testing.assert_array_equal(shipped.predict(obs, deterministic=True, action_masks=masks)[0],
                                  model.predict(obs, deterministic=True, action_masks=masks)[0])
    logits = [m.policy.get_distribution(th.as_tensor(obs)).distribution.logits.detach().numpy()
              for m in (shipped, model)]
    np.testing.assert_allclose(logits[0], logits[1], rtol=1e-6)
    np.testing.assert_allclose(logits[0], trained_logits, atol=1e-2)


def test_ppo_is_selectable_as_the_flat_learner_of_one_network(smoke_run, tmp_path):
    from stable_baselines3 import PPO

    from hrl_highway.agents.policy_store import load_single_network
    from hrl_highway.run_folder import load_stage_policy, missing_stages, recorded_env_config

    run_dir = tmp_path / "runs"
    profile = tmp_path / "ppo.yaml"
    profile.write_text(yaml.safe_dump({"base": "smoke", "stages": {"flat": {
        "learner": "ppo", "select_freq": 128, "select_episodes": 1,
        "hyperparams": {"n_steps": 32, "batch_size": 32, "n_epochs": 1, "learning_rate": "lin_3.0e-4"}}}}))
    assert main(["train", "flat", "--profile", str(profile), "--run-dir", str(run_dir), "--no-progress"]) == 0
    folder = run_dir / "flat"
    assert not (folder / "lateral.zip").exists() and missing_stages(run_dir, ["flat"]) == []
    model = PPO.load(folder / "policy.zip", device="cpu")
    done = json.loads((folder / "done.json").read_text())
    selection = selection_of(folder)
    # rollouts of 2 envs x 32 steps: evaluations at the first rollout start past 128 and 256, and the final model
    assert [entry["step"] for entry in selection["history"]] == [128, 256, 320]
    assert done["selected_step"] == selection["best"]["step"] == model.num_timesteps
    assert weights_digest(model) == done["weights"] == selection["best"]["weights"]
    assert model.lr_schedule(1.0) == pytest.approx(3e-4) and model.lr_schedule(0.25) == pytest.approx(0.75e-4)
    stage = yaml.safe_load((folder / "config.yaml").read_text())["stage"]
    assert stage["learner"] == "ppo" and stage["env_config"]["observation"] == "single"
    scalars, hparams, metrics = stage_tensorboard(folder)
    expected = {"train/approx_kl", "train/learning_rate"} | DRIVING_KEYS | TASK_KEYS | EVAL_KEYS
    assert expected <= set(scalars) and set(metrics) <= set(scalars)
    assert hparams["learner"] == "ppo" and hparams["hyperparams.learning_rate"] == "LinearToZero(0.0003)"
    # evaluation and videos drive the torch-free export, which acts as the SB3 model on the recorded env
    policy = load_stage_policy(run_dir, "flat")
    env = gym.make("hrl_highway/DrivingTask-v0", config=recorded_env_config(run_dir, "flat"))
    obs, _ = env.reset(seed=3)
    for _ in range(60):
        action = policy(obs)
        np.testing.assert_array_equal(action, model.predict(obs, deterministic=True)[0])
        obs, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            obs, _ = env.reset()
    # shipped as a PPO file with its export beside it, both the trained weights rounded to float16
    for name in STAGES:
        if name != "flat":
            shutil.copytree(smoke_run / name, run_dir / name)
    shipped_dir = export_run(run_dir, tmp_path / "pretrained")
    shipped = PPO.load(shipped_dir / "flat" / "policy.zip", device="cpu")
    exported, path = load_single_network(shipped_dir, "flat")
    assert path.name == "policy.npz"
    rng = np.random.default_rng(0)
    batch = rng.uniform(-1.0, 1.0, size=(64, 26)).astype(np.float32)
    model.policy.half().float()
    np.testing.assert_array_equal(shipped.predict(batch, deterministic=True)[0],
                                  model.predict(batch, deterministic=True)[0])
    np.testing.assert_array_equal(exported.predict(batch), model.predict(batch, deterministic=True)[0])


def test_a_stage_resumed_from_a_checkpoint_keeps_the_learning_rate_schedule_of_its_whole_budget(tmp_path):
    from hrl_highway.pipeline import build_model, save_checkpoint

    stage = load_config("smoke", overrides=[
        "flat.learner=ppo", "flat.hyperparams={n_steps: 32, batch_size: 32, n_epochs: 1, learning_rate: lin_1.0e-3}",
    ]).stages["flat"]
    model = build_model(stage, tmp_path, seed=0)
    model.learn(128)
    checkpoint = save_checkpoint(model, tmp_path / "checkpoints")
    model.get_env().close()
    resumed = build_model(stage, tmp_path, seed=0, resume_from=checkpoint)
    assert resumed.num_timesteps == 128

    class Rates(BaseCallback):  # the rate each update used, read at the next rollout's start
        rates: list[tuple[int, float]] = []

        def _on_rollout_start(self) -> None:
            self.rates.append((self.num_timesteps, self.model.policy.optimizer.param_groups[0]["lr"]))

        def _on_step(self) -> bool:
            return True

    resumed.learn(stage.total_timesteps - 128, callback=Rates(), reset_num_timesteps=False)  # as the pipeline resumes
    resumed.get_env().close()
    assert resumed._total_timesteps == stage.total_timesteps == 320
    # each update's rate is 1e-3 times what is left of the stage's 320 steps (not of the 192 left after the resume)
    assert [step for step, _ in Rates.rates[1:]] == [192, 256]
    for step, rate in Rates.rates[1:]:
        assert rate == pytest.approx(1e-3 * (1.0 - step / 320))


def test_the_master_learns_with_one_torch_thread_even_in_a_process_of_its_own(smoke_run, tmp_path):
    from hrl_highway.pipeline import build_model

    run_dir = tmp_path / "runs"
    for stage in ("lane_keeping_left", "lane_keeping_right", "lane_change_left", "lane_change_right"):
        shutil.copytree(smoke_run / stage, run_dir / stage)
    threads = th.get_num_threads()
    th.set_num_threads(2)  # torch's default on a 2-core machine, before any ManeuverA2C set it
    try:
        model = build_model(load_config("smoke").stages["master"], run_dir, seed=0)
        assert th.get_num_threads() == 1
        model.env.close()
    finally:
        th.set_num_threads(threads)


def test_lane_change_env_hands_over_to_the_runs_driving_in_lane_networks(smoke_run):
    from hrl_highway.agents.policy_store import ManeuverNetworks
    from hrl_highway.pipeline import stage_env_config

    stage = load_config("smoke").stages["lane_change_right"]
    env = gym.make(stage.env_id, config=stage_env_config(stage, smoke_run))
    env.reset(seed=0)
    policy = env.unwrapped.handover_policy
    assert isinstance(policy, ManeuverNetworks)
    assert set(policy.files.values()) == {smoke_run / "lane_keeping_right" / f"{role}.npz"
                                          for role in ("lateral", "longitudinal")}
    # the stage's record keeps its settings, no policies
    assert "handover_policy" not in yaml.safe_load((smoke_run / stage.name / "config.yaml").read_text())["stage"][
        "env_config"]


def test_ctrl_c_inside_a_rollout_checkpoints_the_weights_of_the_rollouts_start(tmp_path, monkeypatch):
    from hrl_highway import pipeline

    def interrupt(self):
        if self.model.num_timesteps >= 250:  # rollouts of 2 envs x 10 steps: this one started at 240
            raise KeyboardInterrupt
        return True

    monkeypatch.setattr(pipeline.StageProgress, "_on_step", interrupt)
    profile = tmp_path / "resume.yaml"
    profile.write_text(yaml.safe_dump(RESUME_PROFILE))
    run_dir = tmp_path / "runs"
    assert main(["train", RESUME_STAGE, "--profile", str(profile), "--run-dir", str(run_dir)]) == 130
    checkpoint = run_dir / RESUME_STAGE / "checkpoints" / "step_240"
    record = json.loads((checkpoint / "checkpoint.json").read_text())
    assert record["step"] == 240 and pair_digest(checkpoint) == record["weights"]
    assert A2C.load(checkpoint / "lateral.zip", device="cpu").num_timesteps == 240
    assert [e["step"] for e in record["selection"]["history"]] == [160]
    assert not (run_dir / ".lock").read_text()  # released on the way out


def test_an_entropy_schedule_of_the_profile_reaches_the_maneuver_learner():
    """``longitudinal_kwargs.ent_coef: lin_0.05`` becomes a :class:`LinearToZero` for that learner only, and the
    built pair's longitudinal A2C starts at 0.05 with the schedule kept for its updates."""
    from hrl_highway.agents.maneuver_a2c import ManeuverA2C
    from hrl_highway.agents.schedules import LinearToZero
    from hrl_highway.pipeline import learner_kwargs

    config = load_config("smoke", ["lane_keeping_left.hyperparams.longitudinal_kwargs.ent_coef=lin_0.05"])
    stage = config.stages["lane_keeping_left"]
    kwargs = learner_kwargs(stage)
    schedule = kwargs["longitudinal_kwargs"]["ent_coef"]
    assert isinstance(schedule, LinearToZero) and schedule(0.5) == pytest.approx(0.025)
    assert not callable(kwargs.get("ent_coef", 0.0)) and "ent_coef" not in kwargs.get("lateral_kwargs", {})
    model = ManeuverA2C(stage.env_id, n_envs=2, vec_env="dummy", env_kwargs={"config": stage.env_config}, **kwargs)
    assert model.longitudinal.ent_coef == pytest.approx(0.05) and model.longitudinal.ent_coef_schedule is schedule
    assert model.lateral.ent_coef_schedule is None
    model.env.close()


def test_gap_input_saturation_is_trained_into_the_network_and_kept_by_its_exports(tmp_path):
    """``gap_input_saturation: 4.0``: the acceleration network of driving in lane (whose input has a gap, D_LF)
    learns with :class:`SaturatedInputs` on that input, the steering network (no gap) without it; the run folder's
    numpy export bounds the same input, and the policy the evaluation loads acts as the SB3 network."""
    from hrl_highway.agents.saturated_inputs import SaturatedInputs
    from hrl_highway.envs.indicators import gap_input_positions
    from hrl_highway.run_folder import load_stage_policy, recorded_env_config

    run_dir = tmp_path / "runs"
    assert main(["train", "lane_keeping_left", "--profile", "smoke", "--run-dir", str(run_dir), "--no-progress",
                 "--set", "lane_keeping_left.gap_input_saturation=4.0"]) == 0
    folder = run_dir / "lane_keeping_left"
    longitudinal, lateral = A2C.load(folder / "longitudinal.zip"), A2C.load(folder / "lateral.zip")
    extractor = longitudinal.policy.pi_features_extractor
    assert isinstance(extractor, SaturatedInputs) and extractor.saturated_inputs == gap_input_positions("lk_left_ap")
    assert extractor.saturation == 4.0 and type(lateral.policy.pi_features_extractor).__name__ == "FlattenExtractor"
    assert yaml.safe_load((folder / "config.yaml").read_text())["stage"]["gap_input_saturation"] == 4.0
    exported = NumpyPolicy.load_npz(folder / "longitudinal.npz")
    assert exported.saturated_inputs.tolist() == [4] and exported.saturation == 4.0
    policy = load_stage_policy(run_dir, "lane_keeping_left")
    env = gym.make("hrl_highway/LaneKeeping-v0", config=recorded_env_config(run_dir, "lane_keeping_left"))
    obs, _ = env.reset(seed=5)
    for _ in range(40):
        action = policy(obs)
        assert action[1] == longitudinal.predict(obs["longitudinal"], deterministic=True)[0]
        obs, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            break


def test_gap_input_saturation_is_refused_for_a_learner_without_network_pairs(tmp_path):
    profile = tmp_path / "bad.yaml"
    profile.write_text(yaml.safe_dump({"base": "smoke", "stages": {"master": {"gap_input_saturation": 4.0}}}))
    with pytest.raises(ValueError, match=r"master\.gap_input_saturation: got 4\.0, allowed for maskable_a2c: null"):
        load_config(profile)


def _train_smoke_lane_keeping(run_dir, *overrides, selection_class=None):
    from hrl_highway.pipeline import train_stage

    profile = load_config("smoke", overrides=list(overrides))
    return train_stage(profile.stages["lane_keeping_left"], profile, run_dir, progress=False,
                       selection_class=selection_class)


def test_a_stage_trains_past_its_budget_as_one_longer_run_while_no_evaluation_meets_the_bounds(tmp_path):
    """``max_timesteps``: with an offset bound no network meets (1 um), the stage trains on past its 320 steps, an
    evaluation's 160 at a time, to 640; its evaluations, weights and selection are those of a stage given 640 steps
    from the start."""
    bound = "lane_keeping_left.select_max_offset=1.0e-6"
    extended = _train_smoke_lane_keeping(tmp_path / "extended", bound, "lane_keeping_left.max_timesteps=640")
    longer = _train_smoke_lane_keeping(tmp_path / "longer", bound, "lane_keeping_left.total_timesteps=640")
    assert extended["timesteps"] == longer["timesteps"] == 640
    history = selection_of(tmp_path / "extended" / "lane_keeping_left")["history"]
    assert [entry["step"] for entry in history] == [160, 320, 480, 640]
    assert history == selection_of(tmp_path / "longer" / "lane_keeping_left")["history"]
    assert extended["weights"] == longer["weights"] and extended["selected_step"] == longer["selected_step"]


def test_training_past_the_budget_evaluates_where_one_longer_run_does_when_rollouts_do_not_divide_the_interval(
        tmp_path):
    """Rollouts of 20 steps (2 envs x 10) and evaluations every 150 steps: one longer run evaluates at the first
    rollout at or past each multiple (160, 300, 460, 600) and at its end (760); training past the budget of 300 to
    750 evaluates at the same steps, once each (learning 150 steps at a time evaluated at 600 inside and again at
    620, where the longer run does not)."""
    settings = ("lane_keeping_left.select_min_speed=500.0", "lane_keeping_left.select_freq=150")  # never met
    extended = _train_smoke_lane_keeping(tmp_path / "extended", *settings, "lane_keeping_left.total_timesteps=300",
                                         "lane_keeping_left.max_timesteps=750")
    longer = _train_smoke_lane_keeping(tmp_path / "longer", *settings, "lane_keeping_left.total_timesteps=750")
    history = selection_of(tmp_path / "extended" / "lane_keeping_left")["history"]
    assert [entry["step"] for entry in history] == [160, 300, 460, 600, 760]
    assert history == selection_of(tmp_path / "longer" / "lane_keeping_left")["history"]
    assert extended["weights"] == longer["weights"] and extended["timesteps"] == longer["timesteps"] == 760


def test_a_stage_stops_at_its_budget_once_an_evaluation_meets_the_bounds(tmp_path):
    from hrl_highway.pipeline import BestModelSelection

    class Met(BestModelSelection):  # as if the evaluation at 160 steps had met the bounds
        def within_bounds(self) -> bool:
            return self.best is not None

    done = _train_smoke_lane_keeping(tmp_path, "lane_keeping_left.select_max_offset=1.0e-6",
                                     "lane_keeping_left.max_timesteps=640", selection_class=Met)
    assert done["timesteps"] == 320
    assert [entry["step"] for entry in selection_of(tmp_path / "lane_keeping_left")["history"]] == [160, 320]


@pytest.mark.parametrize(("overrides", "message"), [
    (["lane_keeping_left.max_timesteps=100"], r"max_timesteps: got 100, allowed: null or at least total_timesteps"),
    (["lane_keeping_left.max_timesteps=640"], r"max_timesteps: got 640, allowed: null \(training past total_timesteps"
                                              r" waits for an evaluation within the selection's bounds"),
    (["lane_keeping_left.max_timesteps=640", "lane_keeping_left.select_max_offset=0.3",
      "lane_keeping_left.hyperparams={longitudinal_kwargs: {ent_coef: lin_0.05}}"],
     r"max_timesteps: got 640, allowed: null while hyperparams\.longitudinal_kwargs\.ent_coef is a schedule"),
])
def test_training_past_the_budget_is_refused_without_bounds_or_with_a_schedule(overrides, message):
    with pytest.raises(ValueError, match=message):
        load_config("smoke", overrides=overrides)


def test_a_stage_killed_past_its_budget_resumes_the_extension(tmp_path):
    """Killed at the evaluation of step 480, past its 320 steps, and resumed from its checkpoint at 320: it trains on
    to 640, with one evaluation per 160 steps, none of the discarded branch, and selects among them. (A resumed run
    starts its envs anew, so its weights are not those of an uninterrupted run.)"""
    profile = tmp_path / "extended.yaml"
    profile.write_text(yaml.safe_dump({"base": "smoke", "stages": {RESUME_STAGE: {
        "select_max_offset": 1.0e-6, "max_timesteps": 640}}}))
    command = [sys.executable, "-m", "hrl_highway.cli", "train", RESUME_STAGE, "--profile", str(profile),
               "--run-dir", str(tmp_path / "runs"), "--no-progress"]
    env = {k: v for k, v in os.environ.items() if k != KILL_VARIABLE}
    killed = subprocess.run(command, capture_output=True, text=True, timeout=300,
                            env={**env, KILL_VARIABLE: "evaluation:480"})
    assert killed.returncode == -signal.SIGKILL, killed.stderr
    discarded = selection_of(tmp_path / "runs" / RESUME_STAGE)["history"][-1]
    assert discarded["step"] == 480
    resumed = subprocess.run(command, capture_output=True, text=True, timeout=300, env=env)
    assert resumed.returncode == 0, resumed.stderr
    folder = tmp_path / "runs" / RESUME_STAGE
    done, selection = json.loads((folder / "done.json").read_text()), selection_of(folder)
    assert done["timesteps"] == 640 and [entry["step"] for entry in selection["history"]] == [160, 320, 480, 640]
    assert selection["history"][2]["weights"] != discarded["weights"]
    assert done["weights"] == selection["best"]["weights"] == pair_digest(folder)
