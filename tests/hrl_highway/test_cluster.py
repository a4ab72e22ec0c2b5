"""Independent trainings on a local Ray with two workers (sweep and curves), the serial path, the Ray options."""

from __future__ import annotations

import json
import sys

import pytest
import yaml

from hrl_highway.cli import main
from hrl_highway.cluster import RunExecutor
from hrl_highway.curves import run_curves
from hrl_highway.extras import MissingExtraError
from hrl_highway.run_folder import DONE
from hrl_highway.sweep import parse_seeds

ray = pytest.importorskip("ray", reason="the extra 'cluster' (in 'dev') is not installed")


@pytest.fixture(scope="module")
def local_ray():
    """A local Ray with two workers for the module; the executors use it as it is and leave it running."""
    started = not ray.is_initialized()
    if started:
        ray.init(num_cpus=2, include_dashboard=False, logging_level="WARNING")
    yield ray
    if started:
        ray.shutdown()


def test_sweep_trains_each_seed_in_its_own_run_folder_on_ray(local_ray, tmp_path, capsys):
    out = tmp_path / "sweep"
    assert main(["sweep", "--seeds", "0,1", "--profiles", "smoke", "--out", str(out), "--stages",
                 "lane_keeping_left", "lane_keeping_right", "--no-progress"]) == 0
    printed = capsys.readouterr().out
    assert "as Ray tasks on a local Ray, 2 at once" in printed
    for seed in (0, 1):
        run = out / f"smoke-seed{seed}"
        for stage in ("lane_keeping_left", "lane_keeping_right"):
            done = json.loads((run / stage / "done.json").read_text())
            assert done["timesteps"] == 320
            assert yaml.safe_load((run / stage / "config.yaml").read_text())["seed"] == seed
        assert not (run / "master").exists()  # only the stages asked for
    table = printed[printed.index("mean return of each stage's evaluation:"):].splitlines()[1:]
    assert table[0].split() == ["run", "lane_keeping_left", "lane_keeping_right"]
    assert [line.split()[0] for line in table[1:3]] == ["smoke-seed0", "smoke-seed1"]
    # the seeds give different runs
    returns = [json.loads((out / f"smoke-seed{s}" / "lane_keeping_left" / "done.json").read_text())["evaluation"]
               ["mean_return"] for s in (0, 1)]
    assert returns[0] != returns[1]


def test_curves_runs_train_as_ray_tasks(local_ray, tmp_path):
    lines = []
    with RunExecutor(cpus_per_run=1) as executor:
        assert executor.mode == "ray" and executor.slots == 2
        records = run_curves(tmp_path, stages=("lane_keeping_left",), seeds=2, epochs=1, settings=(1,),
                             updates_per_epoch=5, vec_env="dummy", env_config={"duration": 30}, log=lines.append,
                             executor=executor)
    assert [(r["seed"], r["trained"]) for r in records] == [(0, True), (1, True)]
    for seed in (0, 1):
        folder = tmp_path / "lane_keeping_left" / f"n1_seed{seed}"
        assert json.loads((folder / DONE).read_text())["env_steps"] == 5 * 10
        assert json.loads((folder / "run.json").read_text())["seed"] == seed
    assert any("as Ray tasks" in line for line in lines)
    assert sum(" done in " in line for line in lines) == 2


def test_a_failing_ray_task_raises_its_own_error(local_ray):
    with RunExecutor() as executor:
        with pytest.raises(ValueError, match="--seeds"):
            executor.map(parse_seeds, [("0,1",), ("x",)])
        assert executor.map(parse_seeds, [("2",), ("0,1",)]) == [[2], [0, 1]]


def test_after_a_failed_map_the_next_gets_its_own_results_only():
    executor = RunExecutor(serial=True)
    with pytest.raises(ValueError, match="--seeds"):
        executor.map(parse_seeds, [("x",), ("0,1",)])  # the first fails, the second never runs
    assert executor.map(parse_seeds, [("2",), ("3,4",)]) == [[2], [3, 4]]


def test_without_ray_the_runs_are_serial_with_a_notice(monkeypatch, tmp_path, capsys):
    monkeypatch.setitem(sys.modules, "ray", None)  # what an install without the extra gives
    lines = []
    executor = RunExecutor(log=lines.append)
    assert executor.mode == "serial" and executor.slots == 1
    assert len(lines) == 1 and 'pip install "hrl-highway[cluster]"' in lines[0] and "one after another" in lines[0]
    with pytest.raises(MissingExtraError, match=r"--ray-address auto needs ray.*hrl-highway\[cluster\]"):
        RunExecutor(ray_address="auto")
    out = tmp_path / "sweep"
    assert main(["sweep", "--seeds", "3", "--profiles", "smoke", "--out", str(out), "--stages", "lane_keeping_right",
                 "--no-progress"]) == 0
    printed = capsys.readouterr().out
    assert "ray is not installed" in printed and "one after another in this process" in printed
    assert yaml.safe_load((out / "smoke-seed3" / "lane_keeping_right" / "config.yaml").read_text())["seed"] == 3


def test_bad_ray_options_are_errors_naming_them(capsys):
    with pytest.raises(ValueError, match="--serial and --ray-address"):
        RunExecutor(ray_address="auto", serial=True)
    with pytest.raises(ValueError, match="--cpus-per-run must be positive"):
        RunExecutor(cpus_per_run=0)
    with pytest.raises(SystemExit):  # argparse: not both
        main(["sweep", "--serial", "--ray-address", "auto"])
    assert main(["sweep", "--seeds", "0,x", "--serial"]) == 2
    assert "--seeds: got '0,x', allowed: distinct integers" in capsys.readouterr().err
    assert main(["sweep", "--profiles", "nonexistent", "--serial"]) == 2
    assert "unknown profile 'nonexistent'" in capsys.readouterr().err
