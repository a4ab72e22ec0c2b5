"""Independent trainings as Ray tasks, on a local Ray or a cluster, or one after another in this process.

``hrl-highway curves``, ``tune`` and ``sweep`` train runs that do not depend on each other (seeds, learner
settings, trials, profiles). A :class:`RunExecutor` runs them:

- **on Ray** (the optional extra ``cluster``: ``pip install "hrl-highway[cluster]"``), each run one Ray task
  asking for ``cpus_per_run`` CPUs (default 1, so a 2-core machine trains two runs at once). By default on a
  local Ray started for the command (``ray.init(include_dashboard=False)``, every core of the machine) and
  shut down after it; with ``--ray-address ADDRESS`` (``auto`` for the cluster this machine belongs to,
  ``HOST:6379`` for a head node, ``ray://HOST:10001`` for Ray Client) on a running cluster, whose nodes need
  this package installed and the run folders on a file system shared with this machine, at the same path
  (run folders are given to the tasks as absolute paths). A Ray already initialised in this process (a
  test's, a notebook's) is used as it is and left running;
- **serially** (``--serial``, or by itself, with a printed notice, when ray is not installed): one run after
  another in this process, as the commands did before Ray.

Every run writes its own folder either way, with the same files. Ctrl-C on Ray cancels the runs in flight
(their workers are killed, as with ``kill -9``): they resume or restart as interrupted runs do.
"""

from __future__ import annotations

import argparse
import logging
import os
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

from hrl_highway.extras import available, install_hint, require


@dataclass
class _Pending:
    """A submitted run: its ticket, the call and, on Ray, the task's object reference."""

    ticket: int
    function: Callable[..., Any]
    args: tuple[Any, ...]
    reference: Any = field(default=None)


class RunExecutor:
    """Runs independent trainings as Ray tasks or one after another (module docstring).

    Use it as a context manager: it starts (or connects to) Ray on entry and shuts a Ray it started down on
    exit. Functions given to it must be importable module-level functions (Ray sends them by reference) and
    their arguments picklable.

    :param ray_address: a running cluster's address (``auto``, ``HOST:6379``, ``ray://HOST:10001``);
        ``None``: a local Ray started here (or the one this process already has)
    :param serial: run everything in this process, one run after another, without Ray
    :param cpus_per_run: CPUs each Ray task asks for (more: fewer runs at once)
    :param log: where notices go (``None``: nowhere)
    :raises hrl_highway.extras.MissingExtraError: ``ray_address`` given but ray is not installed
    :raises ValueError: ``ray_address`` with ``serial``, or ``cpus_per_run`` not positive
    """

    def __init__(self, ray_address: str | None = None, serial: bool = False, cpus_per_run: float = 1.0,
                 log: Callable[[str], None] | None = print) -> None:
        if serial and ray_address:
            raise ValueError("--serial and --ray-address exclude each other: --serial runs without Ray")
        if not cpus_per_run > 0:
            raise ValueError(f"--cpus-per-run must be positive, got {cpus_per_run!r}")
        self.ray_address, self.cpus_per_run = ray_address, float(cpus_per_run)
        self._log = log or (lambda text: None)
        if not serial and not available("ray"):
            if ray_address:
                require("ray", "cluster", f"--ray-address {ray_address}")
            self._log(f"ray is not installed ({install_hint('cluster')} runs them on Ray): the runs train one "
                      "after another in this process")
            serial = True
        self.mode = "serial" if serial else "ray"
        self._ray: Any = None
        self._started = False
        self._remote: dict[Callable[..., Any], Any] = {}
        self._pending: deque[_Pending] = deque()
        self._tickets = 0

    # ------------------------------------------------------------------ lifetime
    def __enter__(self) -> RunExecutor:
        if self.mode == "ray":
            # ray is imported here, not at the top: it is the optional extra "cluster"
            ray = require("ray", "cluster", "running the trainings on Ray")
            if not ray.is_initialized():
                ray.init(address=self.ray_address, include_dashboard=False, logging_level=logging.WARNING,
                         log_to_driver=True)
                self._started = True
            self._ray = ray
        return self

    def __exit__(self, exc_type: type[BaseException] | None, *exc: object) -> None:
        if self._ray is not None:
            for pending in self._pending:
                self._ray.cancel(pending.reference, force=True)
            self._pending.clear()
            if self._started:
                self._ray.shutdown()
            self._ray, self._started = None, False

    @property
    def slots(self) -> int:
        """How many runs train at once: 1 serially; on Ray the cluster's CPUs over ``cpus_per_run`` (at least 1)."""
        if self.mode == "serial" or self._ray is None:
            return 1
        cpus = self._ray.cluster_resources().get("CPU", 1.0)
        return max(1, int(cpus // self.cpus_per_run))

    def describe(self) -> str:
        """One line saying where the runs train."""
        if self.mode == "serial":
            return "the runs train one after another in this process"
        where = f"the Ray cluster at {self.ray_address}" if self.ray_address else "a local Ray"
        return f"the runs train as Ray tasks on {where}, {self.slots} at once ({self.cpus_per_run:g} CPU each)"

    # ------------------------------------------------------------------ runs
    @property
    def pending(self) -> int:
        """Submitted runs whose result :meth:`next_done` has not returned yet."""
        return len(self._pending)

    def submit(self, function: Callable[..., Any], *args: Any) -> int:
        """Submit ``function(*args)``: a Ray task at once, or (serially) run by :meth:`next_done`.

        :return: the run's ticket, which :meth:`next_done` returns with its result
        """
        if self.mode == "ray" and self._ray is None:
            raise RuntimeError("RunExecutor: submit() on Ray needs the executor entered (use it in a with block)")
        self._tickets += 1
        pending = _Pending(self._tickets, function, args)
        if self.mode == "ray":
            remote = self._remote.get(function)
            if remote is None:
                remote = self._remote[function] = self._ray.remote(num_cpus=self.cpus_per_run, max_retries=0)(function)
            pending.reference = remote.remote(*args)
        self._pending.append(pending)
        return pending.ticket

    def next_done(self) -> tuple[int, Any]:
        """Wait for a submitted run to finish (serially: run the oldest one).

        :return: its ticket and result
        :raises Exception: the run's own exception (the task's cause on Ray); the other runs keep going
        """
        if not self._pending:
            raise RuntimeError("RunExecutor.next_done(): nothing was submitted")
        if self.mode == "serial":
            pending = self._pending.popleft()
            return pending.ticket, pending.function(*pending.args)
        ready, _ = self._ray.wait([p.reference for p in self._pending], num_returns=1)
        pending = next(p for p in self._pending if p.reference == ready[0])
        self._pending.remove(pending)
        try:
            return pending.ticket, self._ray.get(pending.reference)
        except self._ray.exceptions.RayTaskError as error:
            cause = error.cause if isinstance(getattr(error, "cause", None), BaseException) else None
            raise (cause or error) from error

    def map(self, function: Callable[..., Any], calls: Sequence[tuple[Any, ...]],
            on_start: Callable[[int], None] | None = None,
            on_result: Callable[[int, Any], None] | None = None) -> list[Any]:
        """``[function(*args) for args in calls]``, on Ray all at once (as many at a time as there are slots).

        :param function: a module-level function
        :param calls: the arguments of each run
        :param on_start: called with a run's index when it starts (serially) or is submitted (Ray)
        :param on_result: called with a run's index and result as each finishes, in the order they finish
        :return: the results in the order of ``calls``
        """
        index_of: dict[int, int] = {}
        results: list[Any] = [None] * len(calls)
        for index, args in enumerate(calls):
            if self.mode == "ray" and on_start is not None:
                on_start(index)
            index_of[self.submit(function, *args)] = index
        try:
            for _ in calls:
                if self.mode == "serial" and on_start is not None:
                    on_start(index_of[self._pending[0].ticket])
                ticket, result = self.next_done()
                results[index_of[ticket]] = result
                if on_result is not None:
                    on_result(index_of[ticket], result)
        except BaseException:
            # a run failed (or the caller was interrupted): this map's other runs are dropped from the queue, so
            # that a later map never receives their results
            self._pending = type(self._pending)(p for p in self._pending if p.ticket not in index_of)
            raise
        return results


def absolute(path: str | os.PathLike) -> str:
    """A folder as Ray tasks are given it: absolute, since a worker's working folder is not the caller's."""
    return os.path.abspath(os.fspath(path))


def add_cluster_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``--ray-address``, ``--serial`` and ``--cpus-per-run`` to a command's parser."""
    group = parser.add_argument_group("Ray (the extra 'cluster': pip install \"hrl-highway[cluster]\")")
    where = group.add_mutually_exclusive_group()
    where.add_argument("--ray-address", default=None, metavar="ADDRESS",
                       help="run on this Ray cluster (auto, HOST:6379, ray://HOST:10001; its nodes need hrl-highway "
                            "and the run folders on a shared file system); default: a local Ray on this machine")
    where.add_argument("--serial", action="store_true",
                       help="no Ray: one run after another in this process (the default when ray is not installed)")
    group.add_argument("--cpus-per-run", type=float, default=1.0,
                       help="CPUs each Ray task asks for (default 1: as many runs at once as there are cores)")


def executor_from_args(args: argparse.Namespace, log: Callable[[str], None] | None = print) -> RunExecutor:
    """The :class:`RunExecutor` of the options of :func:`add_cluster_arguments`."""
    return RunExecutor(args.ray_address, args.serial, args.cpus_per_run, log=log)
