"""Run-folder I/O: the writer's lock, atomic folder swaps, stale temporaries, unreadable records."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from hrl_highway.run_folder import (
    KILL_VARIABLE,
    RunFolderError,
    RunFolderLock,
    display_path,
    read_json,
    remove_stale_temporaries,
    replace_folder,
)

HOLD_LOCK = """
import sys, time
from hrl_highway.run_folder import RunFolderLock
with RunFolderLock(sys.argv[1], "a holder"):
    print("locked", flush=True)
    time.sleep(600)
"""


def test_lock_refuses_a_second_process_and_is_released_by_kill_9(tmp_path):
    holder = subprocess.Popen([sys.executable, "-c", HOLD_LOCK, str(tmp_path)], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "locked"
        with pytest.raises(RunFolderError, match=rf"locked by process {holder.pid} \(a holder\)"):
            with RunFolderLock(tmp_path):
                pass
    finally:
        holder.send_signal(signal.SIGKILL)
        holder.wait()
    with RunFolderLock(tmp_path, "the test"):  # the kernel released the dead holder's lock
        assert f"process {os.getpid()} (the test)" in (tmp_path / ".lock").read_text()
        with RunFolderLock(tmp_path):  # re-entrant within a process (train-all holds it, each stage takes it)
            pass
    assert (tmp_path / ".lock").read_text() == ""


def test_taking_the_lock_removes_temporaries_of_dead_writers_only(tmp_path):
    stage = tmp_path / "lane_keeping_left"
    (stage / "checkpoints" / ".tmp_step_400_123").mkdir(parents=True)
    (stage / ".old_best_123").mkdir()
    (stage / ".tmp_selection.json_123").write_text("{")
    (stage / "checkpoints" / ".lateral.123.abcdef12.zip.tmp").write_text("")
    kept = [stage / "checkpoints" / "step_200", stage / "best", stage / "selection.json", tmp_path / ".lock"]
    kept[0].mkdir()
    kept[1].mkdir()
    kept[2].write_text("{}")
    nested = tmp_path / "curves" / ".tmp_run.json_456"  # a nested run folder, which its own writer owns
    nested.parent.mkdir()
    nested.write_text("{")
    (tmp_path / "curves" / ".lock").write_text("")
    with RunFolderLock(tmp_path):
        pass
    assert sorted(p.name for p in tmp_path.rglob("*")) == sorted(
        ["lane_keeping_left", "checkpoints", "step_200", "best", "selection.json", ".lock", "curves", nested.name,
         ".lock"])
    assert remove_stale_temporaries(tmp_path) == []


SWAP = """
import sys
from pathlib import Path
from hrl_highway.run_folder import replace_folder
root = Path(sys.argv[1])
replace_folder(root / ".tmp_best_1", root / "best")
"""


def test_a_kill_inside_a_folder_swap_leaves_old_or_new_never_a_mix(tmp_path):
    for name, content in (("best", "old"), (".tmp_best_1", "new")):
        (tmp_path / name).mkdir()
        (tmp_path / name / "lateral.zip").write_text(content)
    result = subprocess.run([sys.executable, "-c", SWAP, str(tmp_path)],
                            env={**os.environ, KILL_VARIABLE: "folder_swap:best"})
    assert result.returncode == -signal.SIGKILL
    assert not (tmp_path / "best").exists()  # the old folder is aside, complete; the new one is complete too
    (aside,) = tmp_path.glob(".old_best_*")
    assert (aside / "lateral.zip").read_text() == "old" and (tmp_path / ".tmp_best_1" / "lateral.zip").read_text() == "new"
    replace_folder(tmp_path / ".tmp_best_1", tmp_path / "best")
    assert (tmp_path / "best" / "lateral.zip").read_text() == "new"
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(["best", aside.name])  # the dead writer's aside copy
    remove_stale_temporaries(tmp_path)
    assert [p.name for p in tmp_path.iterdir()] == ["best"]


def test_truncated_record_names_its_file(tmp_path):
    path = tmp_path / "done.json"
    path.write_text('{"stage": "flat", "timest')
    with pytest.raises(RunFolderError, match=rf"{path} is not valid JSON"):
        read_json(path)


def test_display_path_is_relative_inside_the_working_folder(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert display_path(tmp_path / "runs" / "lane_keeping_left") == "runs/lane_keeping_left"
    assert display_path("runs") == "runs"
    assert display_path("/elsewhere/runs") == "/elsewhere/runs"  # outside: kept as given


def test_committed_records_carry_no_path_of_the_machine_that_made_them():
    repository = Path(__file__).resolve().parents[2]
    absolute = re.compile(r"(?<![\w.:/])/(?:work|home|root|tmp|Users|mnt|opt|var)/")
    records = [*(repository / "hrl_highway" / "pretrained").glob("*/*.yaml"),
               *(repository / "hrl_highway" / "pretrained").glob("*/*.json"), *(repository / "report").glob("*.md")]
    assert len(records) >= 13
    for path in records:
        assert not absolute.search(path.read_text()), path


def test_a_single_network_stage_loads_its_policy_and_names_a_missing_or_misfit_file(tmp_path):
    import numpy as np
    import yaml

    from hrl_highway.agents.numpy_policy import NumpyPolicy
    from hrl_highway.run_folder import load_stage_policy, missing_stages

    folder = tmp_path / "flat"
    folder.mkdir()
    (folder / "config.yaml").write_text(yaml.safe_dump({"stage": {"learner": "ppo"}}))
    assert missing_stages(tmp_path, ["flat"]) == [("flat", f"{folder / 'policy.npz'} or {folder / 'policy.zip'}")]
    with pytest.raises(FileNotFoundError, match=r"policy\.zip not found \(nor policy\.npz beside it\): the network "
                                                r"of stage 'flat'"):
        load_stage_policy(tmp_path, "flat")
    rng = np.random.default_rng(0)

    def network(n_out: int) -> NumpyPolicy:
        weights = [rng.normal(size=(8, 26)), rng.normal(size=(n_out, 8))]
        return NumpyPolicy(weights, [np.zeros(8), np.zeros(n_out)], "elu", nvec=[n_out] if n_out == 9 else [9, 9],
                           obs_shape=(26,), discrete=n_out == 9)

    network(9).save_npz(folder / "policy.npz")  # one increment only: a network of a pair
    with pytest.raises(ValueError, match=r"policy\.npz: the network of stage 'flat' must take Box\(shape=\(26,\)\) and "
                                         r"output MultiDiscrete\(\[9, 9\]\), but this model takes Box\(shape=\(26,\)\) "
                                         r"and outputs Discrete\(9\)"):
        load_stage_policy(tmp_path, "flat")
    (folder / "policy.npz").unlink()
    network(18).save_npz(folder / "policy.npz")
    policy = load_stage_policy(tmp_path, "flat")
    obs = rng.normal(size=26).astype(np.float32)
    assert policy(obs).shape == (2,) and missing_stages(tmp_path, ["flat"]) == []
