"""
Vectorized-environment layouts for training the maneuver learners.

Four layouts build the same ``VecEnv`` API (auto-reset, ``terminal_observation`` and
``TimeLimit.truncated`` in ``info``, ``reset_infos``) over ``n_envs`` copies of one environment:

* ``"dummy"``: SB3's :class:`~stable_baselines3.common.vec_env.DummyVecEnv`, all envs in this process;
* ``"subproc"``: SB3's :class:`~stable_baselines3.common.vec_env.SubprocVecEnv`, one process per env;
* ``"multi"``: :class:`MultiEnvSubprocVecEnv` (this module): ``n_workers`` blocks of envs stepped in
  parallel, one by this process and the others by worker subprocesses, each block's envs one after the
  other. On a machine with few cores this avoids the context switches and per-env pipe round trips of
  one process per env;
* ``"batched"``: :class:`MultiEnvSubprocVecEnv` with ``batch_policies``: each block's envs are stepped together
  (:func:`prepare_steps`), and the frozen networks that drive inside a step (a lane change's 200-step hand-over,
  every 40 Hz step of the options env's options) are evaluated once per 40 Hz step for all the block's envs that
  need the same networks, as one matrix product. The physics is each env's own, and the trajectories are those
  of ``"multi"``.

:func:`make_maneuver_vec_env` builds any of them with SB3's :func:`~stable_baselines3.common.env_util.make_vec_env`
(every env is wrapped in a ``Monitor``). ``hrl-highway bench-layouts`` measures them.
"""

import importlib
import multiprocessing as mp
import os
import traceback
from collections.abc import Callable, Iterable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecEnv
from stable_baselines3.common.vec_env.base_vec_env import (
    CloudpickleWrapper,
    VecEnvIndices,
    VecEnvObs,
    VecEnvStepReturn,
)
from stable_baselines3.common.vec_env.patch_gym import _patch_env
from stable_baselines3.common.vec_env.subproc_vec_env import _stack_obs
from threadpoolctl import ThreadpoolController

from hrl_highway.envs.policy_requests import drive_lockstep

#: Layout used by :func:`make_maneuver_vec_env` (and ``ManeuverA2C`` given an env id) by default: the fastest
#: or tied for ManeuverA2C training with 32 envs on the shared 2-core machine in
#: ``hrl-highway bench-layouts`` (LaneKeeping-v0: about 4,200-5,300 env steps/s, "dummy"
#: 3,200-5,100 depending on the other load of the machine, "subproc" about 1,400-2,400: its 32 processes
#: mostly wait for the 2 cores).
DEFAULT_VEC_ENV = "multi"

VEC_ENV_LAYOUTS = ("dummy", "subproc", "multi", "batched")


def default_n_workers(n_envs: int) -> int:
    """
    Number of worker processes :class:`MultiEnvSubprocVecEnv` uses when none is given:
    the number of CPU cores this process may run on, at most ``n_envs``.

    :param n_envs: Number of environments to distribute
    :return: Number of workers
    """
    try:
        n_cores = len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        n_cores = os.cpu_count() or 1
    return max(1, min(n_envs, n_cores))


def _preload_in_forkserver(start_method: str) -> None:
    """
    Ask the ``forkserver`` to import this module (hence SB3 and gymnasium) once, so that every worker
    forks from a server that has them already instead of importing them itself (seconds per worker).
    Only has an effect before the process's forkserver starts; other start methods are left alone.

    :param start_method: The start method about to be used
    """
    if start_method == "forkserver":
        mp.get_context("forkserver").set_forkserver_preload([__name__])


#: Wrappers that hand the action to the env unchanged and call its ``step`` once per step of their own, so that a
#: result :func:`prepare_steps` computed on the unwrapped env is what their ``step`` would have produced
TRANSPARENT_WRAPPERS: tuple[type[gym.Wrapper], ...] = (
    Monitor, gym.wrappers.OrderEnforcing, gym.wrappers.PassiveEnvChecker, gym.wrappers.TimeLimit,
    gym.wrappers.RecordEpisodeStatistics,
)


def _requests_env(env: gym.Env) -> Any:
    """The unwrapped env if its steps may ask frozen policies for actions (``MAKES_REQUESTS``, ``step_requests``,
    ``prepared_step``) and every wrapper around it is transparent (:data:`TRANSPARENT_WRAPPERS`), else ``None``."""
    while isinstance(env, gym.Wrapper):
        if type(env) not in TRANSPARENT_WRAPPERS:
            return None
        env = env.env
    if getattr(env, "MAKES_REQUESTS", False) and hasattr(env, "step_requests") and hasattr(env, "prepared_step"):
        return env
    return None


def prepare_steps(envs: Sequence[gym.Env], actions: Sequence[Any]) -> int:
    """
    Compute the next step of every env that writes its step as requests (the lane changes' hand-overs, the
    options env's options) together, the frozen networks of all of them evaluated as one batch per 40 Hz step
    (:func:`hrl_highway.envs.policy_requests.drive_lockstep`), and leave each result in the env's
    ``prepared_step``, which its next ``step(action)`` (through the wrappers) returns. Other envs are left alone.

    :param envs: The envs (wrapped as built)
    :param actions: One action per env, the ones their ``step`` is called with next
    :return: The number of envs prepared
    """
    return _prepare([_requests_env(env) for env in envs], actions)


def _prepare(bases: Sequence[Any], actions: Sequence[Any]) -> int:
    """:func:`prepare_steps` with each env's :func:`_requests_env` given (``None``: not prepared)."""
    generators = {index: base.step_requests(action)
                  for index, (base, action) in enumerate(zip(bases, actions, strict=True)) if base is not None}
    if not generators:
        return 0
    # one BLAS thread: OpenBLAS splits a 16 x 256 x 256 product over threads, which on a loaded 2-core machine
    # measured 950 us instead of 53 us; env blocks run one per core anyway
    with _blas_controller().limit(limits=1, user_api="blas"):
        results = drive_lockstep(generators)
    for index, result in results.items():
        bases[index].prepared_step = result
    return len(generators)


_BLAS_CONTROLLER: list[ThreadpoolController] = []


def _blas_controller() -> ThreadpoolController:
    """threadpoolctl's view of this process's thread pools, made once (its ``limit`` is then cheap, about 8 us)."""
    if not _BLAS_CONTROLLER:
        _BLAS_CONTROLLER.append(ThreadpoolController())
    return _BLAS_CONTROLLER[0]


class _EnvBlock:
    """
    A block of envs and the commands of the worker protocol on them (SB3's ``SubprocVecEnv`` worker
    protocol, for several envs): run in a worker process by :func:`_worker`, or in the parent process by
    :class:`_InProcessConnection`. Commands that address envs carry the block-local indices of the envs.
    The envs are built at the first command, so that a failing constructor is reported like any error.

    :param env_fns: Functions that create the envs of the block
    :param batch_policies: Step the block's envs together (:func:`prepare_steps`), the frozen networks inside
        their steps evaluated for all of them at once; the same results as one env after the other
    """

    def __init__(self, env_fns: list[Callable[[], gym.Env]], batch_policies: bool = False):
        self.env_fns = env_fns
        self.batch_policies = batch_policies
        self.envs: list[gym.Env] = []
        self._request_bases: list[Any] = []  # each env's _requests_env, found once

    def handle(self, cmd: str, data: Any) -> Any:  # noqa: C901
        """
        Execute one command.

        :param cmd: The command
        :param data: Its data
        :return: The answer
        """
        # Import here to avoid a circular import (as SB3's worker does)
        from stable_baselines3.common.env_util import is_wrapped

        if not self.envs and cmd != "close":
            self.envs = [_patch_env(env_fn()) for env_fn in self.env_fns]
            self._request_bases = [_requests_env(env) for env in self.envs]
        envs = self.envs
        if cmd == "step":
            if not self.batch_policies:
                return self._step(data)
            _prepare(self._request_bases, data)
            try:
                return self._step(data)
            finally:  # an env that raised leaves no result of this step for the next one
                for base in self._request_bases:
                    if base is not None:
                        base.prepared_step = None
        if cmd == "reset":
            observations, reset_infos_list = [], []
            for env, (seed, options) in zip(envs, data, strict=True):
                maybe_options = {"options": options} if options else {}
                observation, reset_info = env.reset(seed=seed, **maybe_options)
                observations.append(observation)
                reset_infos_list.append(reset_info)
            return _stack_obs(observations, envs[0].observation_space), reset_infos_list
        if cmd == "render":
            return [env.render() for env in envs]
        if cmd == "close":
            for env in envs:
                env.close()
            return None
        if cmd == "get_spaces":
            return envs[0].observation_space, envs[0].action_space
        if cmd == "env_method":
            indices, method_name, args, kwargs = data
            return [envs[i].get_wrapper_attr(method_name)(*args, **kwargs) for i in indices]
        if cmd == "get_attr":
            indices, attr_name = data
            return [envs[i].get_wrapper_attr(attr_name) for i in indices]
        if cmd == "has_attr":
            answer = True
            for env in envs:
                try:
                    env.get_wrapper_attr(data)
                except AttributeError:
                    answer = False
            return answer
        if cmd == "set_attr":
            indices, attr_name, value = data
            for i in indices:
                setattr(envs[i], attr_name, value)
            return None
        if cmd == "is_wrapped":
            indices, wrapper_class = data
            return [is_wrapped(envs[i], wrapper_class) for i in indices]
        raise NotImplementedError(f"`{cmd}` is not implemented in the worker")

    def _step(self, actions: Any) -> tuple[Any, np.ndarray, np.ndarray, list[dict], dict[int, dict]]:
        """Step every env of the block (each returns its prepared result if :func:`prepare_steps` made one), with
        SB3's auto-reset, ``terminal_observation`` and ``TimeLimit.truncated``."""
        envs = self.envs
        observations, rewards, dones, infos, reset_infos = [], [], [], [], {}
        for local_idx, (env, action) in enumerate(zip(envs, actions, strict=True)):
            observation, reward, terminated, truncated, info = env.step(action)
            # convert to SB3 VecEnv api
            done = terminated or truncated
            info["TimeLimit.truncated"] = truncated and not terminated
            if done:
                # save final observation where user can get it, then reset
                info["terminal_observation"] = observation
                observation, reset_infos[local_idx] = env.reset()
            observations.append(observation)
            rewards.append(reward)
            dones.append(done)
            infos.append(info)
        return _stack_obs(observations, envs[0].observation_space), np.stack(rewards), np.stack(dones), infos, reset_infos

    def answer(self, cmd: str, data: Any) -> tuple[bool, Any]:
        """
        Execute one command and wrap the outcome as the worker protocol sends it.

        :param cmd: The command
        :param data: Its data
        :return: ``(True, answer)``, or ``(False, (exception, formatted traceback))`` if the command raised
        """
        try:
            return True, self.handle(cmd, data)
        except Exception as error:  # reported to the parent instead of killing the worker
            return False, (error, traceback.format_exc())


def _worker(
    remote: mp.connection.Connection,
    parent_remote: mp.connection.Connection,
    env_fns_wrapper: CloudpickleWrapper,
    batch_policies: bool = False,
) -> None:
    """
    Loop of one worker process of :class:`MultiEnvSubprocVecEnv`. Every command gets one answer
    ``(ok, payload)`` (see :meth:`_EnvBlock.answer`), so that the parent can re-raise a worker's exception.
    """
    parent_remote.close()
    # this process only steps envs, one worker per core: one BLAS thread for the frozen networks inside their steps
    _blas_controller().limit(limits=1, user_api="blas")
    block = _EnvBlock(env_fns_wrapper.var, batch_policies)
    while True:
        try:
            cmd, data = remote.recv()
        except (EOFError, KeyboardInterrupt):
            break
        try:
            ok, payload = block.answer(cmd, data)
            try:
                remote.send((ok, payload))
            except Exception:  # the exception itself cannot be pickled
                remote.send((False, (RuntimeError(str(payload[0])), payload[1])))
        except KeyboardInterrupt:
            break
        if cmd == "close":
            remote.close()
            break


class _InProcessConnection:
    """
    Stands in for the pipe to a worker, for the block of envs that :class:`MultiEnvSubprocVecEnv` steps in
    its own process: a command is executed when its answer is received, so that it runs while the
    worker processes execute theirs.

    :param env_fns: Functions that create the envs of the block
    :param batch_policies: As for :class:`_EnvBlock`
    """

    def __init__(self, env_fns: list[Callable[[], gym.Env]], batch_policies: bool = False):
        self.block = _EnvBlock(env_fns, batch_policies)
        self._pending: tuple[str, Any] | None = None

    def send(self, message: tuple[str, Any]) -> None:
        self._pending = message

    def recv(self) -> tuple[bool, Any]:
        assert self._pending is not None, "recv() without a command"
        (cmd, data), self._pending = self._pending, None
        return self.block.answer(cmd, data)

    def close(self) -> None:
        pass


class MultiEnvSubprocVecEnv(VecEnv):
    """
    Vectorized env that splits ``len(env_fns)`` environments into ``n_workers`` contiguous blocks (sizes
    differ by at most one) stepped in parallel, each block's envs one after the other: with
    ``step_in_process`` (the default) block 0 is stepped by this process itself (while the others work)
    and each other block by a worker subprocess, so that 2 cores are used by 2 processes; without it,
    every block has its own worker subprocess.

    Behaviour is that of SB3's :class:`~stable_baselines3.common.vec_env.SubprocVecEnv` (same order of
    envs, auto-reset with ``info["terminal_observation"]`` and ``info["TimeLimit.truncated"]``,
    ``reset_infos``, seeds and options used at the next ``reset()``), only the process layout differs.
    An exception raised by an env in a worker is re-raised in this process (same type, with the worker's
    traceback as a note). Workers only run environments; they never use torch.

    :param env_fns: Functions that create the environments (called inside the workers)
    :param n_workers: Number of blocks stepped in parallel (processes, this one included with
        ``step_in_process``); ``None`` means one per usable CPU core, at most one per env (:func:`default_n_workers`)
    :param start_method: Start method of the subprocesses, as for ``SubprocVecEnv``:
        ``None`` means ``"forkserver"`` where available, else ``"spawn"``
    :param step_in_process: Step block 0 in this process rather than in a subprocess
    :param batch_policies: Step each block's envs together, the frozen networks that drive inside their steps (a
        lane change's hand-over, the options env's options) evaluated as one batch per 40 Hz step for the block's
        envs (:func:`prepare_steps`); the results are the same as without
    """

    def __init__(
        self,
        env_fns: list[Callable[[], gym.Env]],
        n_workers: int | None = None,
        start_method: str | None = None,
        step_in_process: bool = True,
        batch_policies: bool = False,
    ):
        self.waiting = False
        self.closed = False
        n_envs = len(env_fns)
        if n_envs == 0:
            raise ValueError("MultiEnvSubprocVecEnv needs at least one env function")
        if n_workers is None:
            n_workers = default_n_workers(n_envs)
        if not 1 <= n_workers <= n_envs:
            raise ValueError(f"n_workers must be between 1 and the number of envs ({n_envs}), got {n_workers}")
        self.n_workers = n_workers
        self.step_in_process = step_in_process
        self.batch_policies = batch_policies

        if start_method is None:
            # Fork is not a thread safe method (see SB3 issue #217)
            forkserver_available = "forkserver" in mp.get_all_start_methods()
            start_method = "forkserver" if forkserver_available else "spawn"
        _preload_in_forkserver(start_method)
        ctx = mp.get_context(start_method)

        # Contiguous blocks of env indices, one per worker
        self._blocks: list[np.ndarray] = np.array_split(np.arange(n_envs), n_workers)
        self._slices = [slice(int(block[0]), int(block[-1]) + 1) for block in self._blocks]
        # Global env index -> (worker index, index inside the worker's block)
        self._env_location = [(worker, local) for worker, block in enumerate(self._blocks) for local in range(len(block))]

        self.remotes: list[Any] = []
        self.processes = []
        for worker, block in enumerate(self._blocks):
            block_fns = [env_fns[i] for i in block]
            if worker == 0 and step_in_process:
                self.remotes.append(_InProcessConnection(block_fns, batch_policies))
                continue
            remote, work_remote = ctx.Pipe()
            args = (work_remote, remote, CloudpickleWrapper(block_fns), batch_policies)
            # daemon=True: if the main process crashes, we should not cause things to hang
            process = ctx.Process(target=_worker, args=args, daemon=True)  # type: ignore[attr-defined]
            process.start()
            self.processes.append(process)
            work_remote.close()
            self.remotes.append(remote)

        # Build every block's envs now (in parallel), so that errors surface at construction
        for remote in self.remotes:
            remote.send(("get_spaces", None))
        observation_space, action_space = self._gather(range(n_workers))[0]

        super().__init__(n_envs, observation_space, action_space)

    def _gather(self, workers: Iterable[int]) -> list[Any]:
        """
        Receive the answers of the given workers (each was sent one command). All answers are received
        before a worker-side exception is re-raised here, so that no answer is left in a pipe.

        :param workers: Indices of the workers
        :return: The payloads of the answers, in the order of ``workers``
        """
        payloads, first_error = [], None
        for worker in workers:
            try:
                ok, payload = self.remotes[worker].recv()
            except (EOFError, ConnectionResetError) as error:
                ok, payload = False, (RuntimeError(f"Worker {worker} of MultiEnvSubprocVecEnv died: {error!r}"), "")
            if not ok and first_error is None:
                error, text = payload
                note = f"Raised in worker {worker} of MultiEnvSubprocVecEnv:\n{text}"
                if hasattr(error, "add_note"):
                    error.add_note(note)
                else:  # Python < 3.11
                    error = RuntimeError(note)
                first_error = error
            payloads.append(payload)
        if first_error is not None:
            raise first_error
        return payloads

    def _gather_all(self) -> list[Any]:
        return self._gather(range(self.n_workers))

    def step_async(self, actions: np.ndarray) -> None:
        for remote, env_slice in zip(self.remotes, self._slices, strict=True):
            remote.send(("step", actions[env_slice]))
        self.waiting = True

    def step_wait(self) -> VecEnvStepReturn:
        self.waiting = False
        results = self._gather_all()
        observations, rewards, dones, infos = [], [], [], []
        for env_slice, (observation, reward, done, info, reset_infos) in zip(self._slices, results, strict=True):
            observations.append(observation)
            rewards.append(reward)
            dones.append(done)
            infos.extend(info)
            for local_idx, reset_info in reset_infos.items():
                self.reset_infos[env_slice.start + local_idx] = reset_info
        return _concat_obs(observations, self.observation_space), np.concatenate(rewards), np.concatenate(dones), infos

    def reset(self) -> VecEnvObs:
        for remote, env_slice in zip(self.remotes, self._slices, strict=True):
            remote.send(("reset", list(zip(self._seeds[env_slice], self._options[env_slice], strict=True))))
        results = self._gather_all()
        observations = []
        for env_slice, (observation, reset_infos) in zip(self._slices, results, strict=True):
            observations.append(observation)
            self.reset_infos[env_slice] = reset_infos
        # Seeds and options are only used once
        self._reset_seeds()
        self._reset_options()
        return _concat_obs(observations, self.observation_space)

    def close(self) -> None:
        if self.closed:
            return
        if self.waiting:
            for remote in self.remotes:
                remote.recv()
        for remote in self.remotes:
            try:
                remote.send(("close", None))
                remote.recv()
            except (BrokenPipeError, EOFError, ConnectionResetError):  # worker already gone
                pass
        for process in self.processes:
            process.join()
        for remote in self.remotes:
            remote.close()
        self.closed = True

    def get_images(self) -> Sequence[np.ndarray | None]:
        if self.render_mode != "rgb_array":
            return super().get_images()  # warns, as SubprocVecEnv does
        for remote in self.remotes:
            remote.send(("render", None))
        return [image for images in self._gather_all() for image in images]

    def _per_worker(self, indices: VecEnvIndices) -> tuple[list[int], dict[int, list[int]]]:
        """
        Group env indices by worker.

        :param indices: Global env indices (``None`` for all, an int, or an iterable)
        :return: The list of requested global indices, and for each concerned worker its block-local indices
        """
        global_indices = list(self._get_indices(indices))
        groups: dict[int, list[int]] = {}
        for idx in global_indices:
            worker, local = self._env_location[idx]
            groups.setdefault(worker, []).append(local)
        return global_indices, groups

    def _ask(self, cmd: str, indices: VecEnvIndices, *payload: Any) -> list[Any]:
        """
        Send an indexed command to the concerned workers and collect the per-env answers in the order asked.

        :param cmd: Worker command
        :param indices: Global env indices
        :param payload: Rest of the command's data
        :return: One answer per requested index
        """
        global_indices, groups = self._per_worker(indices)
        for worker, local_indices in groups.items():
            self.remotes[worker].send((cmd, (local_indices, *payload)))
        answers = {worker: iter(payload) for worker, payload in zip(groups, self._gather(groups), strict=True)}
        return [next(answers[self._env_location[idx][0]]) for idx in global_indices]

    def has_attr(self, attr_name: str) -> bool:
        """Check if an attribute exists for a vectorized environment. (see base class)."""
        for remote in self.remotes:
            remote.send(("has_attr", attr_name))
        return all(self._gather_all())

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """Return attribute from vectorized environment (see base class)."""
        return self._ask("get_attr", indices, attr_name)

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Set attribute inside vectorized environments (see base class)."""
        _, groups = self._per_worker(indices)
        for worker, local_indices in groups.items():
            self.remotes[worker].send(("set_attr", (local_indices, attr_name, value)))
        self._gather(groups)

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs) -> list[Any]:
        """Call instance methods of vectorized environments."""
        return self._ask("env_method", indices, method_name, method_args, method_kwargs)

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        """Check if worker environments are wrapped with a given wrapper"""
        return self._ask("is_wrapped", indices, wrapper_class)


def _concat_obs(parts: list[VecEnvObs], space: spaces.Space) -> VecEnvObs:
    """
    Concatenate the stacked observations of consecutive blocks of envs along the env axis.

    :param parts: One stacked observation per block (array, dict or tuple of arrays)
    :param space: The observation space of one env
    :return: The stacked observation of all envs
    """
    if len(parts) == 1:
        return parts[0]
    if isinstance(space, spaces.Dict):
        return {key: np.concatenate([part[key] for part in parts]) for key in space.spaces.keys()}  # type: ignore[call-overload]
    if isinstance(space, spaces.Tuple):
        return tuple(np.concatenate([part[i] for part in parts]) for i in range(len(space.spaces)))  # type: ignore[index]
    return np.concatenate(parts)  # type: ignore[arg-type]


class _RegisteredEnvMaker:
    """
    Picklable env factory for a registered gymnasium env: it carries the ``EnvSpec`` resolved in the
    parent, so that subprocesses started with ``forkserver``/``spawn`` (which have not imported the module
    that registered the id) can build the env too.

    :param env_spec: The resolved spec
    """

    def __init__(self, env_spec: gym.envs.registration.EnvSpec):
        self.env_spec = env_spec

    def __call__(self, **env_kwargs: Any) -> gym.Env:
        return gym.make(self.env_spec, **env_kwargs)


def resolve_env_spec(env_id: str) -> gym.envs.registration.EnvSpec:
    """
    Look up a gymnasium env id in the registry. ``"module:EnvId-v0"`` imports ``module`` first
    (gymnasium's syntax); an unregistered ``"hrl_highway/..."`` id imports ``hrl_highway.envs``, which registers them.

    :param env_id: The env id
    :return: Its ``EnvSpec``
    """
    module, _, name = env_id.rpartition(":")
    if module:
        importlib.import_module(module)
    if name not in gym.registry and name.startswith("hrl_highway/"):
        importlib.import_module("hrl_highway.envs")
    return gym.spec(name)


def make_maneuver_vec_env(
    env_id: str | Callable[..., gym.Env],
    n_envs: int = 32,
    n_workers: int | None = None,
    env_kwargs: dict[str, Any] | None = None,
    seed: int | None = None,
    vec_env: str = DEFAULT_VEC_ENV,
    start_method: str | None = None,
    monitor_dir: str | None = None,
    step_in_process: bool = True,
) -> VecEnv:
    """
    Build ``n_envs`` monitored copies of an environment in one of the layouts of this module,
    with SB3's :func:`~stable_baselines3.common.env_util.make_vec_env` (which wraps each env in a ``Monitor``
    and passes ``seed + rank`` to each env at the first reset). Unlike ``make_vec_env``, ``render_mode``
    is not set to ``"rgb_array"`` unless ``env_kwargs`` asks for it.

    :param env_id: A registered gymnasium env id (``"module:EnvId"`` imports ``module`` first),
        or a callable returning an env (e.g. the env class)
    :param n_envs: Number of environments
    :param n_workers: Parallel blocks of the ``"multi"`` and ``"batched"`` layouts (``None``: one per usable core);
        ignored otherwise
    :param env_kwargs: Keyword arguments of the env constructor (e.g. ``{"config": {"lane": "right"}}``)
    :param seed: Seed of the first reset of env 0 (env ``i`` gets ``seed + i``); ``None`` for random
    :param vec_env: ``"multi"`` (:class:`MultiEnvSubprocVecEnv`), ``"batched"`` (the same, each block's envs
        stepped together with their frozen networks batched: ``batch_policies``), ``"subproc"`` (SB3's
        ``SubprocVecEnv``, one process per env) or ``"dummy"`` (SB3's ``DummyVecEnv``, no subprocess)
    :param start_method: Start method of the subprocesses (``None``: ``"forkserver"`` where available)
    :param monitor_dir: Folder for the ``Monitor`` CSV files (``None``: no files)
    :param step_in_process: ``"multi"`` layout: this process steps the first block of envs itself
        (``n_workers - 1`` subprocesses) rather than leaving every block to a subprocess
    :return: The vectorized env
    """
    env_fn = _RegisteredEnvMaker(resolve_env_spec(env_id)) if isinstance(env_id, str) else env_id
    vec_env_kwargs: dict[str, Any]
    if vec_env == "dummy":
        vec_env_cls: type[VecEnv] = DummyVecEnv
        vec_env_kwargs = {}
    elif vec_env == "subproc":
        _preload_in_forkserver(start_method or ("forkserver" if "forkserver" in mp.get_all_start_methods() else "spawn"))
        vec_env_cls = SubprocVecEnv
        vec_env_kwargs = {"start_method": start_method}
    elif vec_env in ("multi", "batched"):
        vec_env_cls = MultiEnvSubprocVecEnv
        vec_env_kwargs = {"n_workers": n_workers, "start_method": start_method, "step_in_process": step_in_process,
                          "batch_policies": vec_env == "batched"}
    else:
        raise ValueError(f"vec_env must be one of {VEC_ENV_LAYOUTS}, got {vec_env!r}")
    return make_vec_env(
        env_fn,
        n_envs=n_envs,
        seed=seed,
        monitor_dir=monitor_dir,
        env_kwargs=env_kwargs,
        vec_env_cls=vec_env_cls,  # type: ignore[arg-type]
        vec_env_kwargs=vec_env_kwargs,
    )
