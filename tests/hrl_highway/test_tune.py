"""Hyperparameter search: smoke-sized trials, the study resumed from its SQLite file, the best trial as a profile
fragment that trains, the pruner fed by the model selection, bad options."""

from __future__ import annotations

import json
import sys

import pytest
import yaml

from hrl_highway.cli import main
from hrl_highway.config import load_config
from hrl_highway.tune import BEST_FILE, STUDY_FILE, reporting_to, trial_folder, tune, tune_folder

optuna = pytest.importorskip("optuna", reason="the extra 'tune' (in 'dev') is not installed")

#: two smoke trials of driving in lane (320 steps, model selection every 160), one after another here
SMOKE = ["tune", "lane_keeping_left", "--profile", "smoke", "--trials", "2", "--serial", "--no-progress"]


def _study(folder):
    return optuna.load_study(study_name="lane_keeping_left", storage=f"sqlite:///{folder / STUDY_FILE}")


def _sampled(trial) -> tuple:
    return tuple(sorted(trial.params.items()))


def test_trials_resume_and_the_best_fragment_loads_and_trains(tmp_path, capsys):
    run_dir = tmp_path / "runs"
    assert main(SMOKE + ["--run-dir", str(run_dir)]) == 0
    printed = capsys.readouterr().out
    folder = tune_folder(run_dir, "lane_keeping_left")
    study = _study(folder)
    assert [t.state.name for t in study.trials] == ["COMPLETE", "COMPLETE"]
    for trial in study.trials:
        # the pruner's feed: the selection's evaluations at steps 160 and 320, as evaluation 1 and 2
        assert sorted(trial.intermediate_values) == [1, 2]
        stage_folder = trial_folder(folder, trial.number) / "lane_keeping_left"
        done = json.loads((stage_folder / "done.json").read_text())
        assert done["timesteps"] == 320 and trial.value == pytest.approx(done["evaluation"]["mean_return"])
        selection = json.loads((stage_folder / "selection.json").read_text())["history"]
        assert [trial.intermediate_values[k] for k in (1, 2)] == pytest.approx([e["mean_return"] for e in selection])
        recorded = yaml.safe_load((stage_folder / "config.yaml").read_text())["stage"]["hyperparams"]
        assert recorded == trial.user_attrs["hyperparams"]
        assert json.loads((trial_folder(folder, trial.number) / "trial.json").read_text())["state"] == "complete"
    assert _sampled(study.trials[0]) != _sampled(study.trials[1])
    best = max(study.trials, key=lambda t: t.value)
    assert f"best: trial {best.number}" in printed and str(folder / BEST_FILE) in printed

    # the fragment: base smoke, the best trial's hyperparameters over smoke's, everything else smoke's
    fragment = folder / BEST_FILE
    assert yaml.safe_load(fragment.read_text())["base"] == "smoke"
    tuned, smoke = load_config(fragment), load_config("smoke")
    assert tuned.stages["lane_keeping_left"].hyperparams == best.user_attrs["hyperparams"]
    assert tuned.stages["lane_keeping_left"].hyperparams["lateral_kwargs"]["gamma"] != \
        smoke.stages["lane_keeping_left"].hyperparams.get("gamma")
    assert {k: v for k, v in tuned.stages.items() if k != "lane_keeping_left"} == \
        {k: v for k, v in smoke.stages.items() if k != "lane_keeping_left"}
    assert main(["train", "lane_keeping_left", "--profile", str(fragment), "--run-dir", str(tmp_path / "tuned"),
                 "--no-progress"]) == 0
    trained = yaml.safe_load((tmp_path / "tuned" / "lane_keeping_left" / "config.yaml").read_text())
    assert trained["stage"]["hyperparams"] == best.user_attrs["hyperparams"]

    # a trial whose process died (still RUNNING in the study, with its hyperparameters) resumes as it was
    died = study.ask()
    died.set_user_attr("hyperparams", {**best.user_attrs["hyperparams"], "learning_rate": 3.0e-4})
    finished = {t.number: (trial_folder(folder, t.number) / "lane_keeping_left" / "done.json").read_text()
                for t in study.trials if t.state.is_finished()}
    assert main(SMOKE[:4] + ["--trials", "4", "--serial", "--no-progress", "--run-dir", str(run_dir)]) == 0
    printed = capsys.readouterr().out
    assert "2 finished, 1 to resume, 1 new trial(s)" in printed
    study = _study(folder)
    assert [t.state.name for t in study.trials] == ["COMPLETE"] * 4
    resumed = yaml.safe_load((trial_folder(folder, 2) / "lane_keeping_left" / "config.yaml").read_text())
    assert resumed["stage"]["hyperparams"]["learning_rate"] == 3.0e-4
    # the new trial draws new values (the sampler is not started again from the first trials' seed)
    assert _sampled(study.trials[3]) not in {_sampled(study.trials[0]), _sampled(study.trials[1])}
    for number, text in finished.items():  # finished trials are not trained again
        assert (trial_folder(folder, number) / "lane_keeping_left" / "done.json").read_text() == text


def test_the_pruner_stops_a_trial_at_its_evaluation(tmp_path):
    from hrl_highway.pipeline import train_stage

    class PruneAtOnce:  # what the selection sees of an optuna.Trial
        def __init__(self):
            self.reports = []

        def report(self, value, step):
            self.reports.append((value, step))

        def should_prune(self):
            return True

    trial = PruneAtOnce()
    config = load_config("smoke")
    selection = reporting_to(trial)
    record = train_stage(config.stages["lane_keeping_left"], config, tmp_path, progress=False,
                         selection_class=selection)
    # the first evaluation (at 160 of 320 steps) is reported and prunes: the training stops there, the stage
    # still ends with its selected model and evaluation
    assert [step for _, step in trial.reports] == [1]
    assert [s.pruned_at for s in selection.instances] == [1]
    assert 160 <= record["timesteps"] < 320 and record["evaluation"]["episodes"] == 2


def test_bad_options_and_missing_prerequisites_are_named(tmp_path, capsys, monkeypatch):
    with pytest.raises(ValueError, match="--sampler: got 'grid', allowed: tpe, random"):
        tune("lane_keeping_left", profile="smoke", run_dir=tmp_path, sampler="grid")
    with pytest.raises(ValueError, match="--trials: got 0, allowed: an integer of at least 1"):
        tune("lane_keeping_left", profile="smoke", run_dir=tmp_path, trials=0)
    # a lane change needs the finished driving in lane of its target lane in the run folder
    assert main(["tune", "lane_change_left", "--profile", "smoke", "--run-dir", str(tmp_path), "--serial"]) == 2
    error = capsys.readouterr().err
    assert "'lane_keeping_left'" in error and f"hrl-highway train lane_keeping_left --run-dir {tmp_path}" in error
    assert not tune_folder(tmp_path, "lane_change_left").exists()
    # a study is resumed only with the settings it was made with
    run_dir = tmp_path / "runs"
    tune("lane_keeping_left", profile="smoke", run_dir=run_dir, trials=1, timesteps=160, log=None)
    with pytest.raises(ValueError, match=r"other settings \(stage, total_timesteps differ\)"):
        tune("lane_keeping_left", profile="smoke", run_dir=run_dir, trials=2, log=None)
    monkeypatch.setitem(sys.modules, "optuna", None)  # an install without the extra
    assert main(["tune", "lane_keeping_left", "--profile", "smoke", "--run-dir", str(tmp_path), "--serial"]) == 2
    assert 'hrl-highway tune needs optuna, which is not installed' in capsys.readouterr().err
