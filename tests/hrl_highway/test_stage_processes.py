"""Stages side by side: the order of prerequisites, the worker limit, failures, and the same weights as one by one."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from hrl_highway.cli import main
from hrl_highway.config import STAGES
from hrl_highway.envs import registry
from hrl_highway.run_folder import RunFolderError, RunFolderLock
from hrl_highway.stage_processes import JobFailed, run_when_ready

#: a small graph shaped like the pipeline's: two chains, a job needing both, and a free one
NEEDS = {"a1": (), "b1": (), "a2": ("a1",), "b2": ("b1",), "top": ("a2", "b2"), "free": ()}


def recording(folder: Path, seconds: float = 0.2, fail: str | None = None, meet: tuple[str, ...] = ()):
    """A job that records when it starts and ends. A job named in ``meet`` also waits (up to 60 s) until another
    job of ``meet`` has started, so that jobs which may run side by side do, however slowly processes start on a
    loaded machine."""

    def target(job: str) -> None:
        (folder / f"{job}.start").write_text(repr(time.time()))
        others = [folder / f"{other}.start" for other in meet if other != job]
        deadline = time.time() + 60.0
        while job in meet and not any(path.exists() for path in others) and time.time() < deadline:
            time.sleep(0.01)
        time.sleep(seconds)
        if job == fail:
            raise RuntimeError(f"{job} fails on purpose")
        (folder / f"{job}.end").write_text(repr(time.time()))

    return target


def times(folder: Path, job: str) -> tuple[float, float]:
    return float((folder / f"{job}.start").read_text()), float((folder / f"{job}.end").read_text())


@pytest.mark.parametrize("workers", [1, 2, 3])
def test_a_job_starts_after_what_it_needs_and_never_more_than_workers_run(tmp_path, workers):
    # the first two jobs without needs wait for each other when two may run: they then overlap for sure
    meet = ("a1", "b1") if workers > 1 else ()
    finished = run_when_ready(list(NEEDS), NEEDS, recording(tmp_path, meet=meet), workers, log=None)

    assert sorted(finished) == sorted(NEEDS)
    spans = {job: times(tmp_path, job) for job in NEEDS}
    for job, needs in NEEDS.items():
        assert all(spans[job][0] >= spans[need][1] for need in needs), (job, spans)
    # at any job's start, the jobs running then (itself included) are at most `workers`
    for start, _ in spans.values():
        assert sum(s <= start < e for s, e in spans.values()) <= workers
    if workers > 1:  # independent jobs did overlap
        assert any(s1 < e2 and s2 < e1 for j1, (s1, e1) in spans.items() for j2, (s2, e2) in spans.items() if j1 < j2)


def test_a_failed_job_stops_what_needs_it_and_names_both(tmp_path, capfd):
    lines: list[str] = []
    with pytest.raises(JobFailed, match=r"failed: a1 \(exit code 1\); not started: .*a2.*top"):
        run_when_ready(list(NEEDS), NEEDS, recording(tmp_path, fail="a1"), 2, log=lines.append)

    assert "a1 fails on purpose" in capfd.readouterr().err  # the process printed its traceback
    assert not (tmp_path / "a2.start").exists() and not (tmp_path / "top.start").exists()
    assert (tmp_path / "b1.end").exists()  # the job running beside it finished
    assert any(line.startswith("a1: failed (exit code 1)") for line in lines)


def test_needs_outside_the_jobs_count_as_finished_and_cycles_are_refused(tmp_path):
    assert run_when_ready(["a2"], NEEDS, recording(tmp_path, 0.0), 2, log=None) == ["a2"]
    with pytest.raises(ValueError, match=r"cycle.*'x'"):
        run_when_ready(["x", "y"], {"x": ("y",), "y": ("x",)}, recording(tmp_path, 0.0), 2, log=None)
    with pytest.raises(ValueError, match="workers must be at least 1"):
        run_when_ready(["x"], {}, recording(tmp_path, 0.0), 0, log=None)


PARENT = """
import sys, time
from pathlib import Path
from hrl_highway.run_folder import RunFolderLock
from hrl_highway.stage_processes import run_when_ready

run_dir = Path(sys.argv[1])

def job(name):
    with RunFolderLock(run_dir, "job"):  # re-entrant in the job's process: the parent's lock is its lock too
        (run_dir / "job.started").write_text("")
    time.sleep(3.0)
    (run_dir / "job.ended").write_text("")

with RunFolderLock(run_dir, "parent"):
    run_when_ready(["job"], {}, job, 1, log=None)
"""


def test_the_run_folder_stays_locked_while_a_job_process_lives_even_if_its_parent_is_killed(tmp_path):
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    parent = subprocess.Popen([sys.executable, "-c", PARENT, str(run_dir)])
    try:
        deadline = time.time() + 60
        while not (run_dir / "job.started").exists():
            assert parent.poll() is None and time.time() < deadline, "the job never started"
            time.sleep(0.05)
        parent.send_signal(signal.SIGKILL)
        parent.wait()
        with pytest.raises(RunFolderError, match="is locked by"):
            with RunFolderLock(run_dir, "intruder"):
                pass
        while True:  # the lock goes with the job's process
            try:
                with RunFolderLock(run_dir, "next"):
                    break
            except RunFolderError:
                assert time.time() < deadline, "the lock outlived the job"
                time.sleep(0.1)
        assert (run_dir / "job.ended").exists()
    finally:
        parent.kill()


def test_two_workers_train_the_smoke_pipeline_to_the_same_weights(smoke_run, tmp_path, capsys):
    run_dir = tmp_path / "runs"
    assert main(["train-all", "--profile", "smoke", "--run-dir", str(run_dir), "--workers", "2"]) == 0

    out = capsys.readouterr().out
    for stage in STAGES:
        done = json.loads((run_dir / stage / "done.json").read_text())
        alone = json.loads((smoke_run / stage / "done.json").read_text())
        assert (done["weights"], done["selected_step"], done["evaluation"]) == (
            alone["weights"], alone["selected_step"], alone["evaluation"]), stage
        assert f"{stage}: started" in out and f"{stage}: finished" in out
    # the master started only after the four maneuvers had finished
    lines = out.splitlines()
    master = next(i for i, line in enumerate(lines) if "master: started" in line)
    assert all(any(f"{s}: finished" in line for line in lines[:master]) for s in registry.STAGES["master"].prerequisites)
    # a second run over the finished folder trains nothing and starts no stage process
    assert main(["train-all", "--profile", "smoke", "--run-dir", str(run_dir), "--workers", "2"]) == 0
    assert "started" not in capsys.readouterr().out


def test_workers_below_one_are_refused_at_the_command_line(tmp_path, capsys):
    assert main(["train-all", "--profile", "smoke", "--run-dir", str(tmp_path / "r"), "--workers", "0"]) == 2
    assert "--workers must be at least 1, got 0" in capsys.readouterr().err
    assert not (tmp_path / "r").exists()
