"""
Maneuver learner of Duan et al. (2020): one pair of A2C learners per driving maneuver.

Each maneuver is learned by two Stable-Baselines3 :class:`~stable_baselines3.A2C` learners at once on
the same cars (the paper's APRL stand-in, synchronous here):

* the **lateral** learner (SP-Net / SV-Net) sees ``obs["lateral"]``, chooses the steering-increment
  index (index 0 of the env's ``MultiDiscrete([9, 9])`` action) and learns from ``info["rewards"]["lateral"]``;
* the **longitudinal** learner (AP-Net / AV-Net) sees ``obs["longitudinal"]``, chooses the
  acceleration-increment index (index 1) and learns from ``info["rewards"]["longitudinal"]``.

How SB3 is reused (nothing of SB3 is patched):

* each learner is a genuine ``A2C`` (own policy, ``RolloutBuffer``, RMSprop optimizer, ``train()``,
  ``save()``), built on a :class:`LearnerEnvView`: a ``VecEnv`` that only exposes the learner's
  observation space, its ``Discrete`` action space and ``num_envs`` of the one real env;
* :class:`ManeuverA2C` is an :class:`~stable_baselines3.common.on_policy_algorithm.OnPolicyAlgorithm`
  whose ``learn()``, ``_setup_learn()``, callback handling and ``dump_logs()`` are SB3's, inherited;
  it overrides ``collect_rollouts()`` with a joint loop (both policies act, the joined action steps the
  real env, each learner's ``RolloutBuffer`` gets its own reward) and ``train()``, which calls each
  learner's own, unmodified ``A2C.train()``;
* one SB3 ``Logger`` (configured as SB3 does from ``tensorboard_log``/``verbose``) is shared: each
  learner logs through a :class:`PrefixedLogger` that files its keys under its role.

Logged keys (TensorBoard, and any other format configured), grouped as SB3 groups them with the role in front
of a learner's own groups:

* ``<role>/train/<key>`` for ``<role>`` in ``lateral``, ``longitudinal``: each learner's ``A2C.train()`` keys
  (``policy_loss``, ``value_loss``, ``entropy_loss``, ``explained_variance``, ``learning_rate``; ``n_updates``
  is excluded from TensorBoard, as SB3 does);
* ``<role>/ep_rew_mean``: each learner's own mean episode return (of ``info["rewards"][<role>]``);
* ``rollout/``: SB3's ``ep_rew_mean`` and ``ep_len_mean`` (the env's scalar return) and the driving
  statistics of :class:`ManeuverEpisodeStatistics` (``crash_rate``, ``lane_departure_rate``,
  ``lane_change_success_rate``, ``courteous_lane_change_success_rate``, ``collision_<kind>_rate``,
  ``mean_speed_kmh``);
* ``time/``: SB3's ``fps``, ``time_elapsed``, ``total_timesteps``.
"""

import contextlib
import os
import pathlib
import sys
import time
import uuid
import zipfile
from collections import deque
from copy import deepcopy
from typing import Any, ClassVar, TypeVar

import gymnasium as gym
import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3 import A2C
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import INFO, Logger
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm
from stable_baselines3.common.policies import ActorCriticPolicy, BasePolicy
from stable_baselines3.common.save_util import json_to_data
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, Schedule
from stable_baselines3.common.utils import obs_as_tensor, safe_mean
from stable_baselines3.common.vec_env import VecEnv, VecMonitor, is_vecenv_wrapped
from stable_baselines3.common.vec_env.base_vec_env import VecEnvIndices, VecEnvObs, VecEnvStepReturn

from .vec_env import DEFAULT_VEC_ENV, make_maneuver_vec_env

SelfManeuverA2C = TypeVar("SelfManeuverA2C", bound="ManeuverA2C")

LATERAL = "lateral"
LONGITUDINAL = "longitudinal"

#: Learner roles; the position of a role is the index of its action in the env's MultiDiscrete action
LEARNER_KEYS: tuple[str, ...] = (LATERAL, LONGITUDINAL)


def paper_policy_kwargs() -> dict[str, Any]:
    """
    Network layout of the paper for each learner: separate policy and value networks,
    two hidden layers of 256 ELU units each.

    :return: A fresh ``policy_kwargs`` dict for SB3's ``ActorCriticPolicy``
    """
    return dict(net_arch=dict(pi=[256, 256], vf=[256, 256]), activation_fn=th.nn.ELU)


class LearnerEnvView(VecEnv):
    """
    What one learner sees of the joint maneuver ``VecEnv``: the observation space ``venv.observation_space[key]``,
    the action space ``Discrete(venv.action_space.nvec[action_index])`` and ``venv.num_envs``.

    ``A2C`` is constructed (and loaded) on this view so that it builds its policy and ``RolloutBuffer``
    for its own sub-spaces. The view cannot be reset or stepped (the joint env is stepped by
    :class:`ManeuverA2C`), so a learner's own ``learn()`` fails loudly; attribute and method queries
    (``get_attr``, ``env_method``, ...) go to the joint env.

    :param venv: The joint maneuver env
    :param key: Observation key (and role) of the learner
    :param action_index: Index of the learner's action in the MultiDiscrete action
    """

    def __init__(self, venv: VecEnv, key: str, action_index: int):
        self.venv = venv
        self.key = key
        self.action_index = action_index
        assert isinstance(venv.observation_space, spaces.Dict) and isinstance(venv.action_space, spaces.MultiDiscrete)
        observation_space = venv.observation_space.spaces[key]
        action_space = spaces.Discrete(int(venv.action_space.nvec[action_index]))
        super().__init__(venv.num_envs, observation_space, action_space)

    def _not_steppable(self) -> RuntimeError:
        return RuntimeError(
            f"The {self.key} learner's env is a view of the joint maneuver env and cannot be reset or stepped: "
            "train the pair with ManeuverA2C.learn()"
        )

    def reset(self) -> VecEnvObs:
        raise self._not_steppable()

    def step_async(self, actions: np.ndarray) -> None:
        raise self._not_steppable()

    def step_wait(self) -> VecEnvStepReturn:
        raise self._not_steppable()

    def close(self) -> None:
        """Does nothing: the joint env belongs to :class:`ManeuverA2C` (or its caller)."""

    def get_images(self):
        return self.venv.get_images()

    def has_attr(self, attr_name: str) -> bool:
        return self.venv.has_attr(attr_name)

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return self.venv.get_attr(attr_name, indices)

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        return self.venv.set_attr(attr_name, value, indices)

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs) -> list[Any]:
        return self.venv.env_method(method_name, *method_args, indices=indices, **method_kwargs)

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        return self.venv.env_is_wrapped(wrapper_class, indices=indices)


class PrefixedLogger(Logger):
    """
    A :class:`~stable_baselines3.common.logger.Logger` with no outputs of its own that records every
    key into another logger under ``prefix/``: ``train/policy_loss`` becomes ``lateral/train/policy_loss``,
    so that the learner's SB3 groups (``train/``) stay recognisable under its role.
    Exclusions (e.g. ``exclude="tensorboard"``) are kept. ``dump`` and ``log`` go to the target.

    :param target: The logger that owns the output formats
    :param prefix: The prefix (e.g. ``"lateral"``)
    """

    def __init__(self, target: Logger, prefix: str):
        super().__init__(folder=target.get_dir(), output_formats=[])
        self.target = target
        self.prefix = prefix

    def prefixed(self, key: str) -> str:
        """
        :param key: A key as SB3 records it (e.g. ``train/entropy_loss``)
        :return: The key as it is recorded in the target (e.g. ``lateral/train/entropy_loss``)
        """
        return f"{self.prefix}/{key}"

    def record(self, key: str, value: Any, exclude: str | tuple[str, ...] | None = None) -> None:
        self.target.record(self.prefixed(key), value, exclude)

    def record_mean(self, key: str, value: float | None, exclude: str | tuple[str, ...] | None = None) -> None:
        self.target.record_mean(self.prefixed(key), value, exclude)

    def dump(self, step: int = 0) -> None:
        self.target.dump(step)

    def log(self, *args, level: int = INFO) -> None:
        self.target.log(*args, level=level)

    def get_dir(self) -> str | None:
        return self.target.get_dir()

    def close(self) -> None:
        """Does nothing: the target owns the output files."""


#: the world's collision classes (``info["collision_kind"]``), logged per kind
COLLISION_KINDS = ("rear_end", "hit_from_behind", "side")


class ManeuverEpisodeStatistics:
    """
    Driving statistics of the training episodes, from the env's ``info`` dicts, logged under ``rollout/``:

    * ``rollout/crash_rate``: fraction of the last ``window`` finished episodes with ``info["crashed"]``
      true at any step (over episodes that report ``crashed``);
    * ``rollout/lane_departure_rate``: the same for ``info["lane_departure"]``;
    * ``rollout/lane_change_success_rate``: mean of ``info["success"]`` at the last step, over the last
      ``window`` episodes that report ``success`` (lane-change envs);
    * ``rollout/mean_speed_kmh``: ``3.6 * info["speed"]`` averaged over all env steps since the last
      :meth:`record`; an info that stands for ``info["option_steps"]`` steps (an options env's decision, whose
      info holds the speed at its last step) weighs that many steps;
    * ``rollout/collision_<kind>_rate`` for the world's collision classes ``rear_end``, ``hit_from_behind`` and
      ``side`` (``info["collision_kind"]``, the failure taxonomy of the evaluations): the share of the last
      ``window`` episodes whose first collision was of that kind;
    * ``rollout/courteous_lane_change_success_rate``: the share of the last ``window`` lane-change episodes that
      succeeded without forcing the new follower to brake harder than 2 m/s^2 or leaving a time gap under
      0.5 s (``info["courteous"]``).

    A statistic is only logged once some episode (or step) reported its key.

    :param n_envs: Number of envs of the VecEnv
    :param window: Number of finished episodes the rates are computed over
    """

    def __init__(self, n_envs: int, window: int = 100):
        self.window = window
        self.crashes: deque[bool] = deque(maxlen=window)
        self.lane_departures: deque[bool] = deque(maxlen=window)
        self.successes: deque[bool] = deque(maxlen=window)
        self.courteous_successes: deque[bool] = deque(maxlen=window)
        self.collision_kinds: deque[str | None] = deque(maxlen=window)
        self.speed_sum = 0.0
        self.speed_count = 0
        self.reset_envs(n_envs)

    def reset_envs(self, n_envs: int) -> None:
        """
        Forget the episodes in progress (call when the VecEnv is reset).

        :param n_envs: Number of envs of the VecEnv
        """
        # Per env: None while the episode reported no such key, else whether it happened at some step
        self._crashed: list[bool | None] = [None] * n_envs
        self._departed: list[bool | None] = [None] * n_envs
        self._collision_kind: list[str | None] = [None] * n_envs

    def update(self, infos: list[dict[str, Any]], dones: np.ndarray) -> None:
        """
        :param infos: The infos of one ``VecEnv.step``
        :param dones: The dones of the same step
        """
        for idx, info in enumerate(infos):
            crashed = info.get("crashed")
            if crashed is not None:
                self._crashed[idx] = bool(crashed) or bool(self._crashed[idx])
            if self._collision_kind[idx] is None:
                self._collision_kind[idx] = info.get("collision_kind")
            departed = info.get("lane_departure")
            if departed is not None:
                self._departed[idx] = bool(departed) or bool(self._departed[idx])
            speed = info.get("speed")
            if speed is not None:
                steps = int(info.get("option_steps", 1))
                self.speed_sum += float(speed) * steps
                self.speed_count += steps
            if dones[idx]:
                if self._crashed[idx] is not None:
                    self.crashes.append(self._crashed[idx])
                    self.collision_kinds.append(self._collision_kind[idx])
                if self._departed[idx] is not None:
                    self.lane_departures.append(self._departed[idx])
                success = info.get("success")
                if success is not None:
                    self.successes.append(bool(success))
                    if "courteous" in info:
                        self.courteous_successes.append(bool(success) and bool(info["courteous"]))
                self._crashed[idx] = self._departed[idx] = self._collision_kind[idx] = None

    def record(self, logger: Logger) -> None:
        """
        Record the statistics (and restart the speed average).

        :param logger: The logger to record into
        """
        if len(self.crashes) > 0:
            logger.record("rollout/crash_rate", float(np.mean(self.crashes)))
        if len(self.lane_departures) > 0:
            logger.record("rollout/lane_departure_rate", float(np.mean(self.lane_departures)))
        if len(self.successes) > 0:
            logger.record("rollout/lane_change_success_rate", float(np.mean(self.successes)))
        if len(self.courteous_successes) > 0:
            logger.record("rollout/courteous_lane_change_success_rate", float(np.mean(self.courteous_successes)))
        if len(self.collision_kinds) > 0:
            for kind in COLLISION_KINDS:
                logger.record(f"rollout/collision_{kind}_rate",
                              sum(k == kind for k in self.collision_kinds) / len(self.collision_kinds))
        if self.speed_count > 0:
            logger.record("rollout/mean_speed_kmh", 3.6 * self.speed_sum / self.speed_count)
        self.speed_sum = 0.0
        self.speed_count = 0


class ManeuverA2C(OnPolicyAlgorithm):
    """
    Two synchronous A2C learners, lateral and longitudinal, trained together on one maneuver env
    (see the module docstring for the env contract and the design).

    The env has a ``Dict`` observation with (at least) the keys ``"lateral"`` and ``"longitudinal"``, a
    ``MultiDiscrete([n_lat, n_lon])`` action (steering index, acceleration index) and reports
    ``info["rewards"] = {"lateral": r_lat, "longitudinal": r_lon}`` at every step; the scalar reward is
    only used for ``rollout/ep_rew_mean``. A flat baseline whose two observations are the same vector
    works unchanged. (A ``VecNormalize`` wrapper would normalize the observations of both learners, but its
    reward normalization only reaches the scalar reward, not ``info["rewards"]``.)

    The defaults are the paper's: learning rate 1e-4, ``n_steps=10``, ``gamma=0.99``, ``gae_lambda=1.0``,
    ``ent_coef=0.01``, RMSprop (alpha 0.99, eps ``rms_prop_eps=1e-5`` as SB3's A2C), separate policy and
    value networks of 2x256 ELU (:func:`paper_policy_kwargs`); ``vf_coef=0.5`` and ``max_grad_norm=0.5``
    are SB3's A2C defaults. Every hyperparameter applies to both learners; ``lateral_kwargs`` and
    ``longitudinal_kwargs`` override any ``A2C`` constructor argument for one learner (except ``n_steps``,
    which the joint rollout needs to be common), e.g. ``lateral_kwargs=dict(ent_coef=0.02)``.

    Attributes: ``learners`` (dict role -> ``A2C``; also ``lateral`` and ``longitudinal``), ``env``
    (the joint ``VecEnv``), ``num_timesteps`` (env steps summed over all envs, shared by both learners).

    Callbacks are SB3 callbacks called with this object as ``model`` (``model.save``, ``model.logger``,
    ``model.get_env()`` and ``model.num_timesteps`` work as with SB3 algorithms). In ``on_step``,
    ``self.locals`` holds (as in SB3's ``collect_rollouts``) ``env``, ``callback``, ``n_rollout_steps``,
    ``n_steps``, ``actions`` (the joint action array sent to the env), ``new_obs`` (dict of arrays),
    ``rewards`` (the env's scalar rewards), ``dones``, ``infos``, and per learner, as dicts keyed by role,
    ``learner_actions``, ``values``, ``log_probs`` (tensors as the policies return them) and
    ``learner_rewards`` (the learners' rewards before timeout bootstrapping); the ``learn()`` locals
    (``total_timesteps``, ...) are there from ``on_training_start`` on.

    :param env: The maneuver env: a ``VecEnv``, a ``gym.Env`` (wrapped in ``Monitor`` and ``DummyVecEnv``
        as SB3 does), or an env id, built with :func:`~hrl_highway.agents.vec_env.make_maneuver_vec_env`
        (``n_envs`` envs in the ``vec_env`` layout, with ``env_kwargs``). ``None`` only for loading.
    :param policy: Policy of each learner (``"MlpPolicy"`` or an ``ActorCriticPolicy`` subclass)
    :param learning_rate: Learning rate of each learner (float or schedule of the progress remaining)
    :param n_steps: Steps per env between updates (batch = ``n_steps * n_envs`` transitions per learner)
    :param gamma: Discount factor
    :param gae_lambda: GAE lambda; 1.0 is the classic A2C advantage (discounted return minus value)
    :param ent_coef: Entropy coefficient, a float or a schedule of the progress remaining (e.g.
        :class:`~hrl_highway.agents.schedules.LinearToZero`; also in ``lateral_kwargs``/``longitudinal_kwargs``).
        SB3's ``A2C`` takes a float: a learner with a schedule keeps it as ``ent_coef_schedule`` (saved in its
        zip) and gets ``ent_coef`` set from it before each of its updates (logged as ``<role>/train/ent_coef``)
    :param vf_coef: Value-loss coefficient (SB3's default)
    :param max_grad_norm: Gradient-norm clip (SB3's default)
    :param rms_prop_eps: RMSprop epsilon (SB3's A2C default)
    :param use_rms_prop: RMSprop (the paper's and SB3's default) rather than Adam
    :param normalize_advantage: Normalize the advantages per batch (SB3's option, off in the paper)
    :param policy_kwargs: Policy keyword arguments of each learner; ``None`` means :func:`paper_policy_kwargs`
    :param lateral_kwargs: ``A2C`` constructor arguments that override the above for the lateral learner
    :param longitudinal_kwargs: The same for the longitudinal learner
    :param n_envs: Number of envs when ``env`` is an env id
    :param vec_env: Layout when ``env`` is an env id: ``"multi"`` (a few processes with many envs each),
        ``"subproc"`` (SB3's ``SubprocVecEnv``, forkserver) or ``"dummy"`` (SB3's ``DummyVecEnv``)
    :param n_workers: Worker processes of the ``"multi"`` layout (``None``: one per usable core)
    :param env_kwargs: Env constructor arguments when ``env`` is an env id
    :param monitor_wrapper: Wrap a ``gym.Env`` in ``Monitor`` and a ``VecEnv`` that has no ``Monitor``
        in ``VecMonitor``, so that ``rollout/ep_rew_mean`` and ``rollout/ep_len_mean`` are logged
    :param stats_window_size: Number of episodes the ``rollout/`` statistics are averaged over
    :param tensorboard_log: TensorBoard log folder (``None``: no TensorBoard), as in SB3
    :param verbose: 0 silent, 1 training logs on stdout, 2 debug (as in SB3)
    :param seed: Seed of the random generators and of the env; the lateral learner is seeded with
        ``seed`` and the longitudinal one with ``seed + 1`` (so that equal-sized networks start different)
    :param device: Torch device (``"auto"``: CUDA if available)
    :param torch_threads: If not ``None``, ``torch.set_num_threads(torch_threads)`` at construction
        (process-wide). The default 1 suits the small networks and leaves the cores to the env workers.
    :param _init_setup_model: Whether to build the learners (``False`` for loading)
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = A2C.policy_aliases
    learner_keys: ClassVar[tuple[str, ...]] = LEARNER_KEYS
    #: Constructor arguments that cannot differ between the two learners
    common_learner_args: ClassVar[tuple[str, ...]] = ("n_steps", "env", "device", "_init_setup_model")

    def __init__(
        self,
        env: GymEnv | str | None,
        policy: str | type[ActorCriticPolicy] = "MlpPolicy",
        learning_rate: float | Schedule = 1e-4,
        n_steps: int = 10,
        gamma: float = 0.99,
        gae_lambda: float = 1.0,
        ent_coef: float | Schedule = 0.01,
        vf_coef: float = 0.5,
        max_grad_norm: float = 0.5,
        rms_prop_eps: float = 1e-5,
        use_rms_prop: bool = True,
        normalize_advantage: bool = False,
        policy_kwargs: dict[str, Any] | None = None,
        lateral_kwargs: dict[str, Any] | None = None,
        longitudinal_kwargs: dict[str, Any] | None = None,
        n_envs: int = 32,
        vec_env: str = DEFAULT_VEC_ENV,
        n_workers: int | None = None,
        env_kwargs: dict[str, Any] | None = None,
        monitor_wrapper: bool = True,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        torch_threads: int | None = 1,
        _init_setup_model: bool = True,
    ):
        if torch_threads is not None:
            th.set_num_threads(torch_threads)
        self.torch_threads = torch_threads
        learner_kwargs = {LATERAL: dict(lateral_kwargs or {}), LONGITUDINAL: dict(longitudinal_kwargs or {})}
        for key, kwargs in learner_kwargs.items():
            common = sorted(set(kwargs) & set(self.common_learner_args))
            if common:
                raise ValueError(f"{key}_kwargs cannot override {common}: both learners share them")
        self.learner_kwargs = learner_kwargs
        # Resolved here: SB3 refuses the *name* "MlpPolicy" with a Dict observation space (the pair's)
        policy_class = self._get_policy_from_name(policy) if isinstance(policy, str) else policy
        env = self._build_env(env, n_envs=n_envs, vec_env=vec_env, n_workers=n_workers, env_kwargs=env_kwargs,
                              seed=seed, monitor_wrapper=monitor_wrapper, verbose=verbose)
        if env is not None:
            self._check_env(env)  # before SB3's own (less explicit) action-space assertion

        super().__init__(
            policy_class,
            env,
            learning_rate=learning_rate,
            n_steps=n_steps,
            gamma=gamma,
            gae_lambda=gae_lambda,
            ent_coef=ent_coef,
            vf_coef=vf_coef,
            max_grad_norm=max_grad_norm,
            use_sde=False,
            sde_sample_freq=-1,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            monitor_wrapper=monitor_wrapper,
            policy_kwargs=paper_policy_kwargs() if policy_kwargs is None else policy_kwargs,
            verbose=verbose,
            seed=seed,
            device=device,
            _init_setup_model=False,
            supported_action_spaces=(spaces.MultiDiscrete,),
        )
        self.rms_prop_eps = rms_prop_eps
        self.use_rms_prop = use_rms_prop
        self.normalize_advantage = normalize_advantage
        # Each learner has its own RolloutBuffer; the pair has none
        self.rollout_buffer = None  # type: ignore[assignment]
        self.learners: dict[str, A2C] = {}
        self._episode_statistics: ManeuverEpisodeStatistics | None = None
        if _init_setup_model:
            self._setup_model()

    # ------------------------------------------------------------------ construction

    @staticmethod
    def _build_env(
        env: GymEnv | str | None,
        n_envs: int,
        vec_env: str,
        n_workers: int | None,
        env_kwargs: dict[str, Any] | None,
        seed: int | None,
        monitor_wrapper: bool,
        verbose: int,
    ) -> GymEnv | None:
        """
        Build the VecEnv of an env id; give a ``VecEnv`` without ``Monitor`` a ``VecMonitor``.
        A ``gym.Env`` is left to SB3's ``_wrap_env`` (``Monitor`` + ``DummyVecEnv``).
        """
        if isinstance(env, str):
            if verbose >= 1:
                print(f"Creating {n_envs} {env!r} envs ({vec_env} layout)")
            return make_maneuver_vec_env(env, n_envs=n_envs, n_workers=n_workers, env_kwargs=env_kwargs,
                                         seed=seed, vec_env=vec_env)
        if isinstance(env, VecEnv) and monitor_wrapper and not is_vecenv_wrapped(env, VecMonitor):
            if not all(env.env_is_wrapped(Monitor)):
                if verbose >= 1:
                    print("Wrapping the env in a VecMonitor.")
                env = VecMonitor(env)
        return env

    @classmethod
    def _check_env(cls, env: GymEnv) -> None:
        """Check that the env follows the maneuver-env contract (raise ``ValueError`` otherwise)."""
        obs_space, action_space = env.observation_space, env.action_space
        if not isinstance(obs_space, spaces.Dict) or not set(cls.learner_keys) <= set(obs_space.spaces):
            raise ValueError(
                f"ManeuverA2C needs a Dict observation space with keys {list(cls.learner_keys)}, got {obs_space}"
            )
        if (
            not isinstance(action_space, spaces.MultiDiscrete)
            or action_space.nvec.shape != (len(cls.learner_keys),)
            or np.any(action_space.start != 0)
        ):
            raise ValueError(
                f"ManeuverA2C needs a MultiDiscrete action space with {len(cls.learner_keys)} entries starting at 0 "
                f"({', '.join(cls.learner_keys)}), got {action_space}"
            )

    def learner_env(self, key: str) -> LearnerEnvView:
        """
        :param key: Learner role
        :return: The learner's view of the joint env
        """
        assert self.env is not None, "ManeuverA2C has no env"
        return LearnerEnvView(self.env, key, self.learner_keys.index(key))

    def _learner_constructor_kwargs(self, key: str) -> dict[str, Any]:
        """The ``A2C`` constructor arguments of one learner: the pair's, then the learner's overrides."""
        seed = None if self.seed is None else self.seed + self.learner_keys.index(key)
        kwargs: dict[str, Any] = dict(
            policy=self.policy_class,
            learning_rate=self.learning_rate,
            n_steps=self.n_steps,
            gamma=self.gamma,
            gae_lambda=self.gae_lambda,
            ent_coef=self.ent_coef,
            vf_coef=self.vf_coef,
            max_grad_norm=self.max_grad_norm,
            rms_prop_eps=self.rms_prop_eps,
            use_rms_prop=self.use_rms_prop,
            normalize_advantage=self.normalize_advantage,
            stats_window_size=self._stats_window_size,
            tensorboard_log=self.tensorboard_log,
            # A2C mutates its policy_kwargs (optimizer entries): each learner gets its own copy
            policy_kwargs=deepcopy(self.policy_kwargs),
            seed=seed,
        )
        kwargs.update(self.learner_kwargs[key])
        return kwargs

    def _setup_model(self) -> None:
        self.set_random_seed(self.seed)
        for key in self.learner_keys:
            kwargs = self._learner_constructor_kwargs(key)
            verbose = kwargs.pop("verbose", self.verbose)
            schedule = kwargs["ent_coef"] if callable(kwargs["ent_coef"]) else None
            if schedule is not None:
                kwargs["ent_coef"] = float(schedule(1.0))
            # verbose=0 at construction: the pair already said which device it uses
            learner = A2C(env=self.learner_env(key), device=self.device, verbose=0, **kwargs)
            learner.verbose = verbose
            learner.ent_coef_schedule = schedule  # saved with the learner, so a resumed training keeps it
            self.learners[key] = learner

    @property
    def lateral(self) -> A2C:
        """The lateral (steering) learner."""
        return self.learners[LATERAL]

    @property
    def longitudinal(self) -> A2C:
        """The longitudinal (acceleration) learner."""
        return self.learners[LONGITUDINAL]

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        # Makes SB3's get_parameters()/set_parameters() address both learners' networks and optimizers
        state_dicts = [name for key in self.learner_keys for name in (f"{key}.policy", f"{key}.policy.optimizer")]
        return state_dicts, []

    def set_logger(self, logger: Logger) -> None:
        """
        Set the shared logger (see SB3's ``set_logger``); the learners log into it under their prefix.

        :param logger: The logger
        """
        super().set_logger(logger)
        self._attach_learner_loggers()

    def _attach_learner_loggers(self) -> None:
        for key, learner in self.learners.items():
            learner.set_logger(PrefixedLogger(self.logger, key))

    def set_env(self, env: GymEnv, force_reset: bool = True) -> None:
        """
        Replace the env (same spaces and number of envs, as SB3's ``set_env``), for the pair and both learners.

        :param env: The new env
        :param force_reset: Reset the env before the next training
        """
        env = self._build_env(env, n_envs=self.n_envs, vec_env=DEFAULT_VEC_ENV, n_workers=None, env_kwargs=None,
                              seed=None, monitor_wrapper=True, verbose=self.verbose)
        super().set_env(env, force_reset=force_reset)  # type: ignore[arg-type]
        for key, learner in self.learners.items():
            learner.set_env(self.learner_env(key), force_reset=force_reset)

    # ------------------------------------------------------------------ training

    def _setup_learn(
        self,
        total_timesteps: int,
        callback: MaybeCallback = None,
        reset_num_timesteps: bool = True,
        tb_log_name: str = "run",
        progress_bar: bool = False,
    ) -> tuple[int, BaseCallback]:
        if not self.learners:
            raise RuntimeError("ManeuverA2C has no learners: construct it with _init_setup_model=True or load it")
        env_resets = reset_num_timesteps or self._last_obs is None
        total_timesteps, callback = super()._setup_learn(
            total_timesteps, callback, reset_num_timesteps, tb_log_name, progress_bar
        )
        assert self.env is not None
        if self._episode_statistics is None or reset_num_timesteps:
            self._episode_statistics = ManeuverEpisodeStatistics(self.env.num_envs, self._stats_window_size)
        if env_resets:
            self._episode_statistics.reset_envs(self.env.num_envs)
            # Per learner and env: return and length of the episode in progress (as Monitor keeps them)
            self._learner_returns = {key: np.zeros(self.env.num_envs) for key in self.learner_keys}
            self._episode_lengths = np.zeros(self.env.num_envs, dtype=np.int64)
        assert isinstance(self._last_obs, dict)
        for key, learner in self.learners.items():
            if learner.ep_info_buffer is None or reset_num_timesteps:
                learner.ep_info_buffer = deque(maxlen=learner._stats_window_size)
                learner.ep_success_buffer = deque(maxlen=learner._stats_window_size)
            learner.start_time = self.start_time
            learner._total_timesteps = self._total_timesteps
            learner._num_timesteps_at_start = self._num_timesteps_at_start
            learner.num_timesteps = self.num_timesteps
            learner._last_obs = self._last_obs[key]
            learner._last_episode_starts = self._last_episode_starts
        self._attach_learner_loggers()
        return total_timesteps, callback

    def _update_current_progress_remaining(self, num_timesteps: int, total_timesteps: int) -> None:
        super()._update_current_progress_remaining(num_timesteps, total_timesteps)
        # The learners' learning-rate schedules follow the pair's progress
        for learner in self.learners.values():
            learner._current_progress_remaining = self._current_progress_remaining

    def _learner_step_rewards(self, infos: list[dict[str, Any]]) -> dict[str, np.ndarray]:
        """Each learner's reward of one step, from ``info["rewards"]``."""
        try:
            return {
                key: np.array([info["rewards"][key] for info in infos], dtype=np.float32) for key in self.learner_keys
            }
        except (KeyError, TypeError) as error:
            raise KeyError(
                f"ManeuverA2C needs info['rewards'] = {{{', '.join(repr(k) + ': ...' for k in self.learner_keys)}}} "
                f"at every step; got an info with keys {sorted(infos[0])}"
            ) from error

    def _track_learner_episodes(self, learner_rewards: dict[str, np.ndarray], dones: np.ndarray) -> None:
        """Accumulate each learner's episode return; file finished episodes in its ``ep_info_buffer``."""
        self._episode_lengths += 1
        for key, rewards in learner_rewards.items():
            self._learner_returns[key] += rewards
        if not dones.any():
            return
        # Seconds since the start of learn(), as SB3's dump_logs computes them
        elapsed = round(max((time.time_ns() - self.start_time) / 1e9, sys.float_info.epsilon), 6)
        for idx in np.flatnonzero(dones):
            for key, learner in self.learners.items():
                assert learner.ep_info_buffer is not None
                episode = {"r": round(float(self._learner_returns[key][idx]), 6), "l": int(self._episode_lengths[idx]),
                           "t": elapsed}
                learner.ep_info_buffer.append(episode)
                self._learner_returns[key][idx] = 0.0
            self._episode_lengths[idx] = 0

    def collect_rollouts(  # noqa: C901
        self,
        env: VecEnv,
        callback: BaseCallback,
        rollout_buffer: RolloutBuffer | None,
        n_rollout_steps: int,
    ) -> bool:
        """
        Collect ``n_rollout_steps`` steps of every env with both policies and fill each learner's own
        ``RolloutBuffer`` with its sub-observation, action, reward, value and log-probability.
        Adapted from SB3's ``OnPolicyAlgorithm.collect_rollouts`` (lines marked ``[pair]`` differ);
        timeouts are bootstrapped as there, per learner with its own value of ``terminal_observation[key]``.

        :param env: The joint training env
        :param callback: Callback called at every step (and at the beginning and end of the rollout)
        :param rollout_buffer: Unused (``None``): each learner fills its own ``rollout_buffer``
        :param n_rollout_steps: Number of steps to collect per env
        :return: True if ``n_rollout_steps`` steps were collected, False if a callback stopped training
        """
        assert self._last_obs is not None, "No previous observation was provided"
        assert self._episode_statistics is not None
        learners = self.learners  # [pair]
        for learner in learners.values():  # [pair] each learner: eval mode, empty buffer
            learner.policy.set_training_mode(False)
            learner.rollout_buffer.reset()

        n_steps = 0
        callback.on_rollout_start()

        while n_steps < n_rollout_steps:
            learner_actions, values, log_probs = {}, {}, {}  # [pair] one entry per learner
            with th.no_grad():
                for key, learner in learners.items():  # [pair]
                    # Convert to pytorch tensor
                    obs_tensor = obs_as_tensor(self._last_obs[key], self.device)  # type: ignore[index] # [pair]
                    learner_actions[key], values[key], log_probs[key] = learner.policy(obs_tensor)  # [pair]
            numpy_actions = {key: action.cpu().numpy() for key, action in learner_actions.items()}  # [pair]
            # [pair] join the Discrete actions into the MultiDiscrete action (no clipping: discrete)
            actions = np.stack([numpy_actions[key] for key in self.learner_keys], axis=1)

            new_obs, rewards, dones, infos = env.step(actions)
            learner_rewards = self._learner_step_rewards(infos)  # [pair]

            self.num_timesteps += env.num_envs
            for learner in learners.values():  # [pair] the learners count the same env steps
                learner.num_timesteps = self.num_timesteps

            # Give access to local variables
            callback.update_locals(locals())
            if not callback.on_step():
                return False

            self._update_info_buffer(infos, dones)
            self._episode_statistics.update(infos, dones)  # [pair] crash/lane/speed statistics
            self._track_learner_episodes(learner_rewards, dones)  # [pair] per-learner episode returns
            n_steps += 1

            # Handle timeout by bootstrapping with value function, see SB3 issue #633
            # [pair] batched over the truncated envs, per learner
            timeouts = [
                idx
                for idx, done in enumerate(dones)
                if done and infos[idx].get("terminal_observation") is not None and infos[idx].get("TimeLimit.truncated", False)
            ]
            for key, learner in learners.items():  # [pair]
                buffer_rewards = learner_rewards[key].copy()
                if timeouts:
                    terminal_obs = np.stack([infos[idx]["terminal_observation"][key] for idx in timeouts])
                    terminal_obs_tensor = learner.policy.obs_to_tensor(terminal_obs)[0]
                    with th.no_grad():
                        terminal_values = learner.policy.predict_values(terminal_obs_tensor)  # type: ignore[arg-type]
                    buffer_rewards[timeouts] += learner.gamma * terminal_values.cpu().numpy().flatten()

                learner.rollout_buffer.add(
                    self._last_obs[key],  # type: ignore[index]
                    # Reshape in case of discrete action
                    numpy_actions[key].reshape(-1, 1),
                    buffer_rewards,
                    self._last_episode_starts,  # type: ignore[arg-type]
                    values[key],
                    log_probs[key],
                )
            self._last_obs = new_obs  # type: ignore[assignment]
            self._last_episode_starts = dones

        with th.no_grad():
            for key, learner in learners.items():  # [pair]
                # Compute value for the last timestep
                last_values = learner.policy.predict_values(obs_as_tensor(new_obs[key], self.device))  # type: ignore[index]
                learner.rollout_buffer.compute_returns_and_advantage(last_values=last_values, dones=dones)
                learner._last_obs = new_obs[key]  # type: ignore[index] # [pair] keep the learner's state current
                learner._last_episode_starts = dones

        callback.update_locals(locals())

        callback.on_rollout_end()

        return True

    def train(self) -> None:
        """Update both learners, each with SB3's ``A2C.train()`` on its own rollout buffer (a learner with an entropy
        schedule first gets its ``ent_coef`` for the current progress)."""
        for learner in self.learners.values():
            schedule = getattr(learner, "ent_coef_schedule", None)
            if schedule is not None:
                learner.ent_coef = float(schedule(learner._current_progress_remaining))
                learner.logger.record("train/ent_coef", learner.ent_coef)
            learner.train()

    def dump_logs(self, iteration: int = 0) -> None:
        """
        Write the logs: per learner ``<role>/ep_rew_mean`` (its own episode return) next to its training
        losses (``<role>/train/...``); the driving statistics of :class:`ManeuverEpisodeStatistics`; then SB3's ``rollout/`` and
        ``time/`` keys (``rollout/ep_rew_mean`` is the env's scalar return, ``time/fps`` env steps per second).

        :param iteration: Current logging iteration
        """
        for key, learner in self.learners.items():
            if learner.ep_info_buffer:
                self.logger.record(f"{key}/ep_rew_mean", safe_mean([episode["r"] for episode in learner.ep_info_buffer]))
        if self._episode_statistics is not None:
            self._episode_statistics.record(self.logger)
        super().dump_logs(iteration)

    def learn(
        self: SelfManeuverA2C,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 100,
        tb_log_name: str = "ManeuverA2C",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfManeuverA2C:
        """
        Train both learners (SB3's ``OnPolicyAlgorithm.learn``: collect ``n_steps`` per env, log every
        ``log_interval`` iterations, train).

        :param total_timesteps: Env steps to train for, summed over all envs (a lower bound, as in SB3)
        :param callback: SB3 callback(s) called with this pair as ``model``
        :param log_interval: Iterations (of ``n_steps * n_envs`` env steps) between two log dumps
        :param tb_log_name: Name of the TensorBoard run
        :param reset_num_timesteps: Restart the step count; ``False`` continues it (e.g. after ``load``)
        :param progress_bar: Display a progress bar (tqdm and rich)
        :return: This pair
        """
        return super().learn(
            total_timesteps=total_timesteps,
            callback=callback,
            log_interval=log_interval,
            tb_log_name=tb_log_name,
            reset_num_timesteps=reset_num_timesteps,
            progress_bar=progress_bar,
        )

    # ------------------------------------------------------------------ inference

    def predict(
        self,
        observation: np.ndarray | dict[str, np.ndarray],
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...] | None]:
        """
        Joint action of the pair, as SB3's ``predict``: each learner's ``predict`` on its own
        sub-observation, the actions joined into the MultiDiscrete action (shape ``(2,)`` for one
        observation, ``(n, 2)`` for a batch of ``n``).

        :param observation: The env's Dict observation (one, or a batch as a VecEnv returns it)
        :param state: Unused (no recurrent policy), returned as is
        :param episode_start: Unused
        :param deterministic: Take the most likely actions instead of sampling
        :return: The joint actions and ``state``
        """
        if not isinstance(observation, dict):
            raise ValueError(
                f"ManeuverA2C.predict needs the env's Dict observation with keys {list(self.learner_keys)}, "
                f"got {type(observation).__name__}"
            )
        actions = [self.learners[key].predict(observation[key], deterministic=deterministic)[0] for key in self.learner_keys]
        return np.stack(actions, axis=-1), state

    # ------------------------------------------------------------------ save / load

    @staticmethod
    def pair_folder(path: str | pathlib.Path) -> str:
        """
        The folder a pair is saved in: ``path`` itself, or without a ``.zip`` suffix (so that callbacks
        that save to ``name.zip``, like SB3's ``CheckpointCallback``, get a folder ``name``).

        :param path: The path given to ``save``/``load``
        :return: The folder
        """
        path = os.fspath(path)
        return path[: -len(".zip")] if path.endswith(".zip") else path

    @classmethod
    def learner_file(cls, path: str | pathlib.Path, key: str) -> str:
        """
        :param path: A pair folder (see :meth:`pair_folder`)
        :param key: Learner role
        :return: The learner's zip in that folder (``<folder>/<role>.zip``)
        """
        return os.path.join(cls.pair_folder(path), f"{key}.zip")

    def save(
        self,
        path: str | pathlib.Path,
        exclude: list[str] | None = None,
        include: list[str] | None = None,
    ) -> None:
        """
        Save the pair into the folder ``path`` (created if needed; a ``.zip`` suffix is dropped):
        ``lateral.zip`` and ``longitudinal.zip``, each a standard SB3 ``A2C`` zip that
        ``stable_baselines3.A2C.load`` opens (with ``num_timesteps``, optimizer state and hyperparameters).
        Each zip is written under a temporary name in the folder and then renamed over the final name, so
        a file under the final name is always complete. The two files carry the same ``num_timesteps``,
        which :meth:`load` checks, so a pair torn by a crash between the two renames is detected.

        :param path: The folder
        :param exclude: Attributes of the learners not to save, as for SB3's ``save``
        :param include: Attributes to save although excluded by default, as for SB3's ``save``
        """
        folder = self.pair_folder(path)
        os.makedirs(folder, exist_ok=True)
        for key, learner in self.learners.items():
            final = self.learner_file(folder, key)
            temporary = os.path.join(folder, f".{key}.{os.getpid()}.{uuid.uuid4().hex[:8]}.zip.tmp")
            try:
                learner.save(temporary, exclude=exclude, include=include)
                with open(temporary, "rb+") as file:
                    os.fsync(file.fileno())
                os.replace(temporary, final)
            finally:
                with contextlib.suppress(FileNotFoundError):
                    os.remove(temporary)

    @staticmethod
    def _saved_spaces(file: str, custom_objects: dict[str, Any] | None) -> tuple[spaces.Space, spaces.Space]:
        """Read the observation and action spaces stored in an SB3 zip without loading the networks."""
        if not os.path.isfile(file):
            raise FileNotFoundError(f"No saved learner at {file}")
        try:
            with zipfile.ZipFile(file) as archive:
                data = json_to_data(archive.read("data").decode(), custom_objects=custom_objects)
            return data["observation_space"], data["action_space"]
        except Exception as error:  # BadZipFile, missing entries, undecodable data...
            raise ValueError(f"{file} is not a readable Stable-Baselines3 model zip (truncated or corrupt?): {error!r}") from error

    @classmethod
    def load(  # type: ignore[override]
        cls: type[SelfManeuverA2C],
        path: str | pathlib.Path,
        env: GymEnv | str | None = None,
        device: th.device | str = "auto",
        custom_objects: dict[str, Any] | None = None,
        print_system_info: bool = False,
        force_reset: bool = True,
        lateral_kwargs: dict[str, Any] | None = None,
        longitudinal_kwargs: dict[str, Any] | None = None,
        n_envs: int = 32,
        vec_env: str = DEFAULT_VEC_ENV,
        n_workers: int | None = None,
        env_kwargs: dict[str, Any] | None = None,
        torch_threads: int | None = 1,
        **kwargs: Any,
    ) -> SelfManeuverA2C:
        """
        Load a pair saved by :meth:`save`, each learner with SB3's ``A2C.load``.

        :param path: The pair folder (a ``.zip`` suffix is dropped)
        :param env: The env to continue training on (``VecEnv``, ``gym.Env`` or env id); ``None`` for
            prediction only. Its number of envs may differ from the saved one.
        :param device: Torch device
        :param custom_objects: As for SB3's ``load``
        :param print_system_info: As for SB3's ``load``
        :param force_reset: Reset the env before training (SB3's default, see SB3 issue #597)
        :param lateral_kwargs: Attributes to change in the lateral learner (SB3's ``load`` kwargs)
        :param longitudinal_kwargs: The same for the longitudinal learner
        :param n_envs: Number of envs when ``env`` is an env id
        :param vec_env: Layout when ``env`` is an env id
        :param n_workers: Workers of the ``"multi"`` layout
        :param env_kwargs: Env constructor arguments when ``env`` is an env id
        :param torch_threads: As in the constructor
        :param kwargs: Attributes to change in both learners and the pair (e.g. ``learning_rate``,
            ``tensorboard_log``, ``verbose``), as SB3's ``load`` does
        :return: The pair, with the saved ``num_timesteps`` (continue with ``learn(..., reset_num_timesteps=False)``)
        :raises FileNotFoundError: If a learner's zip is missing
        :raises ValueError: If a zip is truncated or corrupt, if a learner's spaces do not match the env,
            or if the two zips do not belong together (different ``num_timesteps`` or ``n_steps``)
        """
        folder = cls.pair_folder(path)
        files = {key: cls.learner_file(folder, key) for key in cls.learner_keys}
        saved_spaces = {key: cls._saved_spaces(file, custom_objects) for key, file in files.items()}

        model = cls(
            env=env, n_envs=n_envs, vec_env=vec_env, n_workers=n_workers, env_kwargs=env_kwargs, device=device,
            torch_threads=torch_threads, verbose=kwargs.get("verbose", 0), _init_setup_model=False,
        )
        per_learner = {LATERAL: lateral_kwargs or {}, LONGITUDINAL: longitudinal_kwargs or {}}
        for key, file in files.items():
            learner_env = None
            if model.env is not None:
                learner_env = model.learner_env(key)
                saved_obs, saved_action = saved_spaces[key]
                if saved_obs != learner_env.observation_space or saved_action != learner_env.action_space:
                    raise ValueError(
                        f"The {key} learner saved in {file} does not match the env: saved observation space "
                        f"{saved_obs} and action space {saved_action}, but the env's {key} observation space is "
                        f"{learner_env.observation_space} and its {key} action space {learner_env.action_space}"
                    )
            try:
                learner = A2C.load(
                    file, env=learner_env, device=device, custom_objects=custom_objects,
                    print_system_info=print_system_info, force_reset=force_reset, **{**kwargs, **per_learner[key]},
                )
            except Exception as error:
                raise ValueError(f"Could not load the {key} learner from {file}: {error!r}") from error
            model.learners[key] = learner

        lateral, longitudinal = model.lateral, model.longitudinal
        for attribute in ("num_timesteps", "n_steps"):
            if getattr(lateral, attribute) != getattr(longitudinal, attribute):
                raise ValueError(
                    f"{files[LATERAL]} and {files[LONGITUDINAL]} were not saved together: {attribute} "
                    f"{getattr(lateral, attribute)} != {getattr(longitudinal, attribute)}"
                )
        if model.env is None:
            model.observation_space = spaces.Dict({key: model.learners[key].observation_space for key in cls.learner_keys})
            model.action_space = spaces.MultiDiscrete([int(model.learners[key].action_space.n) for key in cls.learner_keys])
        # The pair's own settings are the lateral learner's, minus what only one learner overrode
        for attribute in (
            "num_timesteps", "_n_updates", "n_steps", "gamma", "gae_lambda", "ent_coef", "vf_coef", "max_grad_norm",
            "learning_rate", "normalize_advantage", "tensorboard_log", "verbose", "_stats_window_size",
        ):
            setattr(model, attribute, getattr(lateral, attribute))
        model.seed = lateral.seed
        model.policy_class = lateral.policy_class
        model.policy_kwargs = {k: v for k, v in lateral.policy_kwargs.items() if k not in ("optimizer_class", "optimizer_kwargs")}
        model.__dict__.update({k: v for k, v in kwargs.items() if k in model.__dict__})
        if model.env is not None and model.seed is not None:
            # As SB3's load does (through _setup_model), the new env is seeded with the saved seed
            model.env.seed(model.seed)
        return model

