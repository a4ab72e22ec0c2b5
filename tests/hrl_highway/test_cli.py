"""The command line: --seed and --set on train and train-all."""

from __future__ import annotations

import json

import yaml

from hrl_highway.cli import main


def test_seed_and_overrides_reach_the_stage_and_its_records(tmp_path):
    run_dir = tmp_path / "runs"
    arguments = ["train", "lane_keeping_left", "--profile", "smoke", "--run-dir", str(run_dir), "--no-progress",
                 "--seed", "5", "--set", "lane_keeping_left.total_timesteps=40",
                 "--set", "lane_keeping_left.env_config.duration=30", "--set", "lane_keeping_left.eval_episodes=1"]
    assert main(arguments) == 0
    folder = run_dir / "lane_keeping_left"
    resolved = yaml.safe_load((folder / "config.yaml").read_text())
    assert resolved["seed"] == 5 and resolved["profile"] == "smoke"
    assert resolved["overrides"] == ["lane_keeping_left.total_timesteps=40", "lane_keeping_left.env_config.duration=30",
                                     "lane_keeping_left.eval_episodes=1"]
    assert resolved["stage"]["total_timesteps"] == 40 and resolved["stage"]["eval_episodes"] == 1
    assert resolved["stage"]["env_config"] == {"lane": "left", "noise_scale": 1.0, "duration": 30}
    command = (folder / "command.txt").read_text()
    assert "--seed 5" in command and "--set lane_keeping_left.env_config.duration=30" in command
    done = json.loads((folder / "done.json").read_text())
    assert done["timesteps"] == 40 and done["evaluation"]["episodes"] == 1.0


def test_a_bad_override_fails_before_anything_is_written_naming_the_key(tmp_path, capsys):
    run_dir = tmp_path / "runs"
    for override, message in (("master.total_timesteps=0", "stages.master.total_timesteps: got 0, allowed: an integer >= 1"),
                              ("master.total_timesteps", "--set 'master.total_timesteps': no '=' in it"),
                              ("flat.hyperparams.lr=0.1", "stages.flat.hyperparams: unknown key 'lr'")):
        assert main(["train-all", "--profile", "smoke", "--run-dir", str(run_dir), "--set", override]) == 2
        err = capsys.readouterr().err
        assert err.startswith("hrl-highway: error: ") and message in err and err.count("\n") == 1
    assert not run_dir.exists()
