"""Stages trained side by side: ``hrl-highway train-all --workers N``.

The only order the pipeline needs is a stage's prerequisites (:attr:`hrl_highway.envs.registry.Stage.prerequisites`):
the two driving-in-lane stages, the two lane changes (each over its own lane's networks) and the flat baseline do
not wait for one another, only the master waits for the four maneuvers. :func:`run_when_ready` starts each job in
a process of its own as soon as every job it needs has finished, at most ``workers`` at a time, taking the ready
jobs in the order given (the registry's order for ``train-all``).

- **Same results.** A stage is seeded on its own, trains with one torch thread and reads only the finished
  folders of its prerequisites, so it learns the same weights in any process at any time (a test compares a
  two-worker smoke ``train-all`` with a one-process one, digest by digest).
- **Why it is faster.** A stage keeps about one core busy with its learner and part of another with its env
  workers, so on two cores two stages at once use the time one stage leaves idle.
- **One priority.** Every job runs at the CPU priority of ``train-all``. The flat baseline, which nothing waits
  for, is the longest stage (43 min alone on the 2-core machine): run at a lower priority beside the chain of
  driving in lane, lane changes and master, it was left to finish alone and lengthened the whole run
  (docs/training_speed.md, "Stages side by side").
- **One writer.** The processes are forked from the one holding the run folder's
  :class:`~hrl_highway.run_folder.RunFolderLock`: they share its open lock file, so the folder stays locked while
  any of them lives (a killed parent included), and a stage's own lock is re-entrant in its process.
- **Failures and Ctrl-C.** When a job's process fails, no further job starts; the running ones finish, then
  :class:`JobFailed` names every failed job (its traceback is printed above by its process). Ctrl-C reaches every
  process of the terminal's group: each stage saves its checkpoint on the way out, as when it trains alone, and the
  same command resumes.
"""

from __future__ import annotations

import multiprocessing
import time
from collections.abc import Callable, Mapping, Sequence
from multiprocessing.connection import wait


class JobFailed(RuntimeError):
    """One or more jobs' processes exited with an error (their tracebacks were printed by the processes)."""


def run_when_ready(jobs: Sequence[str], needs: Mapping[str, Sequence[str]], target: Callable[[str], object],
                   workers: int, log: Callable[[str], None] | None = print) -> list[str]:
    """Run ``target(job)`` for every job, each in a forked process, once the jobs it needs have finished.

    :param jobs: the jobs, in the order ready ones start
    :param needs: each job's prerequisites; those not in ``jobs`` are taken as finished already
    :param target: what a process runs (its return value is dropped: results go to files); it must raise to fail
    :param workers: how many processes at most run at once (at least 1)
    :param log: where a line goes when a job starts and ends (``None``: nowhere)
    :return: the jobs in the order they finished
    :raises ValueError: ``workers`` below 1, or a job needing itself through others (a cycle)
    :raises JobFailed: a job's process exited with a non-zero code (after the running ones finished)
    """
    if workers < 1:
        raise ValueError(f"workers must be at least 1, got {workers}")
    pending = list(dict.fromkeys(jobs))
    within = set(pending)
    _check_acyclic(pending, {job: [n for n in needs.get(job, ()) if n in within] for job in pending})
    context = multiprocessing.get_context("fork")  # the lock file is shared with the children (module docstring)
    say = log or (lambda line: None)
    running: dict[int, tuple[str, multiprocessing.process.BaseProcess, float]] = {}  # by process sentinel
    finished: list[str] = []
    failed: list[str] = []
    try:
        while pending or running:
            ready = [j for j in pending if all(n not in within or n in finished for n in needs.get(j, ()))]
            for job in ready[:workers - len(running)] if not failed else []:
                process = context.Process(target=target, args=(job,), name=f"hrl-highway {job}")
                process.start()
                running[process.sentinel] = (job, process, time.time())
                pending.remove(job)
                say(f"{job}: started (process {process.pid})")
            if not running:
                break  # what is left needs a failed job
            for sentinel in wait(list(running)):
                job, process, started = running.pop(sentinel)
                process.join()
                if process.exitcode == 0:
                    finished.append(job)
                    say(f"{job}: finished in {time.time() - started:.0f} s")
                else:
                    failed.append(f"{job} (exit code {process.exitcode})")
                    say(f"{job}: failed (exit code {process.exitcode}); no further job starts")
    except BaseException:  # Ctrl-C: the stages save their checkpoints; the lock is released only after them
        for _, process, _ in running.values():
            process.join()
        raise
    if failed:
        raise JobFailed("failed: " + ", ".join(failed) + (f"; not started: {', '.join(pending)}" if pending else ""))
    return finished


def _check_acyclic(jobs: Sequence[str], needs: Mapping[str, Sequence[str]]) -> None:
    done: set[str] = set()
    for _ in jobs:
        ready = {j for j in jobs if j not in done and all(n in done for n in needs[j])}
        if not ready:
            break
        done |= ready
    if len(done) < len(jobs):
        left = [j for j in jobs if j not in done]
        raise ValueError(f"the jobs {left} need one another in a cycle: {({j: list(needs[j]) for j in left})}")
