r"""
Semi-MDP discounting for the master learner: an option of ``k`` steps is discounted by :math:`\gamma^k`.

The master of Duan et al. (2020) acts on an options env (``hrl_highway/ManeuverSelection-v0``): one
decision runs a maneuver for ``k`` 40 Hz steps and returns the option's discounted return
:math:`R_t = \sum_{i<k_t} \gamma^i r_{t,i}` with ``info["option_steps"] = k_t``. The semi-MDP
(Sutton, Precup & Singh 1999) targets and advantages are then

.. math::

    \delta_t = R_t + \gamma^{k_t} (1 - d_{t+1}) V(s_{t+1}) - V(s_t), \qquad
    A_t = \delta_t + \gamma^{k_t} \lambda (1 - d_{t+1}) A_{t+1}, \qquad \hat R_t = A_t + V(s_t),

SB3's GAE recursion with the per-transition discount :math:`\gamma^{k_t}` in place of :math:`\gamma`
(:math:`\lambda` stays per decision; with ``gae_lambda = 1``, A2C's default, :math:`\hat R_t` is the
n-decision return bootstrapped with :math:`\gamma^{\sum k}`). For a truncated episode the bootstrap
added to the reward is :math:`\gamma^{k_t} V(s_{terminal})`. With :math:`k_t = 1` everywhere both are
SB3's computation exactly.

How it is built on SB3 / sb3-contrib without touching either, nor
:class:`~hrl_highway.agents.maskable_a2c.MaskableA2C`:

* :class:`SemiMDPRolloutBuffer` (:class:`SemiMDPDictRolloutBuffer`) is sb3-contrib's
  ``MaskableRolloutBuffer`` (``MaskableDictRolloutBuffer``) that also stores ``option_steps`` per
  transition and overrides ``compute_returns_and_advantage`` (copied from SB3's ``RolloutBuffer``,
  changed lines marked ``# SemiMDP:``);
* :class:`SemiMDPMaskableA2C` is a ``MaskableA2C`` whose ``collect_rollouts`` runs the inherited loop on an
  :class:`OptionStepsRecorder`: a pass-through ``VecEnvWrapper`` that, after each ``step``, hands the
  ``k`` of every env (``info[option_steps_key]``, 1 when absent) to the buffer for the transition about
  to be added and, for truncated episodes, adds :math:`(\gamma^k - \gamma) V(s_{terminal})` to the reward,
  so that the inherited bootstrap :math:`+\gamma V(s_{terminal})` becomes :math:`+\gamma^k V(s_{terminal})`.

The learner's ``gamma`` must be the env's per-step discount of the option returns: an env that exposes
``option_gamma`` (as ``ManeuverSelectionEnv``) is checked at ``learn()``.

Note that a ``Monitor``'s episode reward is then the sum of the discounted option returns; the task's
undiscounted return is the sum of ``info["option_return_undiscounted"]``.
"""

from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from sb3_contrib.common.maskable.buffers import MaskableDictRolloutBuffer, MaskableRolloutBuffer
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.type_aliases import GymEnv, Schedule
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper
from stable_baselines3.common.vec_env.base_vec_env import VecEnvObs, VecEnvStepReturn

from .maskable_a2c import MaskableA2C

#: ``info`` key of the number of primitive steps an option lasted
OPTION_STEPS_KEY = "option_steps"


def as_option_steps(option_steps: Any, n_envs: int) -> np.ndarray:
    """
    Validate option lengths.

    :param option_steps: One number of steps per env (a scalar is broadcast)
    :param n_envs: Number of envs
    :return: ``(n_envs,)`` int64 array
    :raises ValueError: if a value is not an integer >= 1 or the shape does not match
    """
    values = np.asarray(option_steps)
    if values.ndim == 0:
        values = np.full(n_envs, values)
    if values.shape != (n_envs,):
        raise ValueError(f"Expected {n_envs} option lengths (one per env), got shape {values.shape}: {option_steps!r}")
    as_int = values.astype(np.int64)
    if np.any(as_int != values) or np.any(as_int < 1):
        raise ValueError(f"Option lengths must be integers >= 1, got {values.tolist()}")
    return as_int


class SemiMDPBufferMixin:
    """
    Per-transition option lengths and the semi-MDP return / advantage computation, for rollout buffers
    derived from SB3's ``RolloutBuffer`` (see the module docstring for the formulas).

    ``option_steps[t, e]`` is the number of primitive steps of the option taken at transition ``t`` by env
    ``e`` (1 unless given). Give it to :meth:`add` (``option_steps=``) or, when another component calls
    ``add``, beforehand with :meth:`set_next_option_steps`.
    """

    buffer_size: int
    n_envs: int
    pos: int
    gamma: float
    gae_lambda: float
    rewards: np.ndarray
    values: np.ndarray
    episode_starts: np.ndarray
    advantages: np.ndarray
    returns: np.ndarray
    option_steps: np.ndarray

    def reset(self) -> None:
        self.option_steps = np.ones((self.buffer_size, self.n_envs), dtype=np.int64)
        self._next_option_steps: np.ndarray | None = None
        super().reset()  # type: ignore[misc]

    def set_next_option_steps(self, option_steps: Any) -> None:
        """
        :param option_steps: Option lengths (one per env, or a scalar) of the next transition passed to :meth:`add`
        """
        self._next_option_steps = as_option_steps(option_steps, self.n_envs)

    def add(self, *args, option_steps: Any = None, **kwargs) -> None:
        """
        Add a transition, as the parent class's ``add``.

        :param option_steps: Option lengths of this transition (one per env, or a scalar); default: the value
            given to :meth:`set_next_option_steps` since the last ``add``, else 1
        """
        if option_steps is not None:
            steps = as_option_steps(option_steps, self.n_envs)
        elif self._next_option_steps is not None:
            steps = self._next_option_steps
        else:
            steps = np.ones(self.n_envs, dtype=np.int64)
        self._next_option_steps = None
        self.option_steps[self.pos] = steps
        super().add(*args, **kwargs)  # type: ignore[misc]

    def compute_returns_and_advantage(self, last_values: th.Tensor, dones: np.ndarray) -> None:
        """
        Post-processing step: compute the lambda-return and GAE(lambda) advantage with the per-transition
        discount ``gamma ** option_steps``.

        Copied from ``RolloutBuffer.compute_returns_and_advantage`` (changes marked ``# SemiMDP:``); the
        arithmetic is kept in the same order and precision, so with ``option_steps == 1`` the result is
        bitwise SB3's.

        :param last_values: state value estimation for the last step (one for each env)
        :param dones: if the last step was a terminal step (one bool for each env).
        """
        # Convert to numpy
        last_values = last_values.clone().cpu().numpy().flatten()  # type: ignore[assignment]
        # SemiMDP: discount of each transition, gamma ** k (float64 like SB3's Python-float gamma, then the
        # same float32 rounding SB3's arithmetic applies to it)
        discounts = self.gamma ** self.option_steps.astype(np.float64)

        last_gae_lam = 0
        for step in reversed(range(self.buffer_size)):
            if step == self.buffer_size - 1:
                next_non_terminal = 1.0 - dones.astype(np.float32)
                next_values = last_values
            else:
                next_non_terminal = 1.0 - self.episode_starts[step + 1]
                next_values = self.values[step + 1]
            discount = discounts[step].astype(np.float32)  # SemiMDP
            discount_lambda = (discounts[step] * self.gae_lambda).astype(np.float32)  # SemiMDP
            delta = self.rewards[step] + discount * next_values * next_non_terminal - self.values[step]  # SemiMDP
            last_gae_lam = delta + discount_lambda * next_non_terminal * last_gae_lam  # SemiMDP
            self.advantages[step] = last_gae_lam
        # TD(lambda) estimator, see Github PR #375 or "Telescoping in TD(lambda)"
        # in David Silver Lecture 4: https://www.youtube.com/watch?v=PnHCvfgC_ZA
        self.returns = self.advantages + self.values


class SemiMDPRolloutBuffer(SemiMDPBufferMixin, MaskableRolloutBuffer):
    """
    sb3-contrib's ``MaskableRolloutBuffer`` with option lengths and semi-MDP discounting
    (:class:`SemiMDPBufferMixin`).

    :param buffer_size: Max number of element in the buffer
    :param observation_space: Observation space
    :param action_space: Action space
    :param device: PyTorch device
    :param gae_lambda: Factor for trade-off of bias vs variance for Generalized Advantage Estimator
        Equivalent to classic advantage when set to 1.
    :param gamma: Discount factor per primitive step
    :param n_envs: Number of parallel environments
    """


class SemiMDPDictRolloutBuffer(SemiMDPBufferMixin, MaskableDictRolloutBuffer):
    """
    sb3-contrib's ``MaskableDictRolloutBuffer`` with option lengths and semi-MDP discounting
    (:class:`SemiMDPBufferMixin`). Parameters as :class:`SemiMDPRolloutBuffer`.
    """


class OptionStepsRecorder(VecEnvWrapper):
    """
    Pass-through ``VecEnv`` used by :meth:`SemiMDPMaskableA2C.collect_rollouts`: after every ``step`` it
    gives the buffer the option lengths of the transition about to be added and corrects the truncation
    bootstrap of the inherited collection loop from :math:`\\gamma V` to :math:`\\gamma^k V`.

    :param venv: The training env
    :param model: The learner (for its ``gamma`` and value function)
    :param rollout_buffer: The buffer being filled
    :param option_steps_key: ``info`` key of the option lengths
    """

    def __init__(
        self,
        venv: VecEnv,
        model: "SemiMDPMaskableA2C",
        rollout_buffer: SemiMDPBufferMixin,
        option_steps_key: str = OPTION_STEPS_KEY,
    ):
        super().__init__(venv)
        self.model = model
        self.rollout_buffer = rollout_buffer
        self.option_steps_key = option_steps_key

    def reset(self) -> VecEnvObs:
        return self.venv.reset()

    def step_wait(self) -> VecEnvStepReturn:
        observations, rewards, dones, infos = self.venv.step_wait()
        steps = as_option_steps([info.get(self.option_steps_key, 1) for info in infos], self.num_envs)
        self.rollout_buffer.set_next_option_steps(steps)
        gamma = self.model.gamma
        for idx, done in enumerate(dones):
            # the same condition as the inherited bootstrap (SB3 issue #633), which adds gamma * V(terminal)
            if (
                steps[idx] != 1
                and done
                and infos[idx].get("terminal_observation") is not None
                and infos[idx].get("TimeLimit.truncated", False)
            ):
                terminal_obs = self.model.policy.obs_to_tensor(infos[idx]["terminal_observation"])[0]
                with th.no_grad():
                    terminal_value = self.model.policy.predict_values(terminal_obs)[0]
                rewards[idx] += (gamma ** int(steps[idx]) - gamma) * float(terminal_value.item())
        return observations, rewards, dones, infos


class SemiMDPMaskableA2C(MaskableA2C):
    """
    :class:`~hrl_highway.agents.maskable_a2c.MaskableA2C` for options envs: the discount of a transition
    is ``gamma ** k`` with ``k = info[option_steps_key]`` (1 when absent), see the module docstring.
    With ``k = 1`` everywhere it is ``MaskableA2C`` exactly.

    :param policy: The policy model to use (MlpPolicy, CnnPolicy, MultiInputPolicy, or a
        ``MaskableActorCriticPolicy`` subclass)
    :param env: The environment to learn from (if registered in Gym, can be str)
    :param learning_rate: The learning rate, it can be a function
        of the current progress remaining (from 1 to 0)
    :param n_steps: The number of decisions (options) to run for each environment per update
    :param gamma: Discount factor per primitive step (the options env's, e.g. 0.99 per 40 Hz step)
    :param gae_lambda: Factor for trade-off of bias vs variance for Generalized Advantage Estimator,
        per decision. Equivalent to classic advantage when set to 1.
    :param ent_coef: Entropy coefficient for the loss calculation
    :param vf_coef: Value function coefficient for the loss calculation
    :param max_grad_norm: The maximum value for the gradient clipping
    :param rms_prop_eps: RMSProp epsilon. It stabilizes square root computation in denominator
        of RMSProp update
    :param use_rms_prop: Whether to use RMSprop (default) or Adam as optimizer
    :param rollout_buffer_class: A :class:`SemiMDPBufferMixin` buffer class. If ``None``,
        :class:`SemiMDPRolloutBuffer` or :class:`SemiMDPDictRolloutBuffer` by the observation space.
    :param rollout_buffer_kwargs: Keyword arguments to pass to the rollout buffer on creation.
    :param option_steps_key: ``info`` key of the number of primitive steps of the option just taken
    :param normalize_advantage: Whether to normalize or not the advantage
    :param stats_window_size: Window size for the rollout logging, specifying the number of episodes to average
        the reported success rate, mean episode length, and mean reward over
    :param tensorboard_log: the log location for tensorboard (if None, no logging)
    :param policy_kwargs: additional arguments to be passed to the policy on creation
    :param verbose: Verbosity level: 0 for no output, 1 for info messages (such as device or wrappers used), 2 for
        debug messages
    :param seed: Seed for the pseudo random generators
    :param device: Device (cpu, cuda, ...) on which the code should be run.
        Setting it to auto, the code will be run on the GPU if possible.
    :param _init_setup_model: Whether or not to build the network at the creation of the instance
    """

    rollout_buffer: SemiMDPRolloutBuffer  # type: ignore[assignment]

    def __init__(
        self,
        policy: str | type,
        env: GymEnv | str,
        learning_rate: float | Schedule = 7e-4,
        n_steps: int = 5,
        gamma: float = 0.99,
        gae_lambda: float = 1.0,
        ent_coef: float = 0.0,
        vf_coef: float = 0.5,
        max_grad_norm: float = 0.5,
        rms_prop_eps: float = 1e-5,
        use_rms_prop: bool = True,
        rollout_buffer_class: type[RolloutBuffer] | None = None,
        rollout_buffer_kwargs: dict[str, Any] | None = None,
        option_steps_key: str = OPTION_STEPS_KEY,
        normalize_advantage: bool = False,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        _init_setup_model: bool = True,
    ):
        self.option_steps_key = option_steps_key
        super().__init__(
            policy,  # type: ignore[arg-type]
            env,
            learning_rate=learning_rate,
            n_steps=n_steps,
            gamma=gamma,
            gae_lambda=gae_lambda,
            ent_coef=ent_coef,
            vf_coef=vf_coef,
            max_grad_norm=max_grad_norm,
            rms_prop_eps=rms_prop_eps,
            use_rms_prop=use_rms_prop,
            rollout_buffer_class=rollout_buffer_class,
            rollout_buffer_kwargs=rollout_buffer_kwargs,
            normalize_advantage=normalize_advantage,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            policy_kwargs=policy_kwargs,
            verbose=verbose,
            seed=seed,
            device=device,
            _init_setup_model=False,
        )
        if _init_setup_model:
            self._setup_model()

    def _setup_model(self) -> None:
        """Choose a semi-MDP buffer (unless one was given), then ``MaskableA2C._setup_model``."""
        if self.rollout_buffer_class is None:
            dict_obs = isinstance(self.observation_space, spaces.Dict)
            self.rollout_buffer_class = SemiMDPDictRolloutBuffer if dict_obs else SemiMDPRolloutBuffer
        if not issubclass(self.rollout_buffer_class, SemiMDPBufferMixin):
            raise ValueError(
                f"SemiMDPMaskableA2C needs a SemiMDPBufferMixin rollout buffer (e.g. SemiMDPRolloutBuffer), "
                f"got {self.rollout_buffer_class.__name__}"
            )
        super()._setup_model()

    def _setup_learn(self, *args, **kwargs):
        """SB3's ``_setup_learn``, then the check that the env discounts its option returns with ``gamma``."""
        result = super()._setup_learn(*args, **kwargs)
        self.check_env_gamma()
        return result

    def check_env_gamma(self) -> None:
        """
        :raises ValueError: if the env exposes ``option_gamma`` and it differs from the learner's ``gamma``
        """
        if self.env is None or not self.env.has_attr("option_gamma"):
            return
        env_gammas = [float(g) for g in self.env.get_attr("option_gamma")]
        if any(not np.isclose(g, self.gamma, rtol=0.0, atol=1e-12) for g in env_gammas):
            raise ValueError(
                f"The env discounts its option returns with gamma {env_gammas} but the learner uses gamma "
                f"{self.gamma}: the semi-MDP targets mix two discounts. Use the same value (env config 'gamma')."
            )

    def collect_rollouts(  # type: ignore[override]
        self,
        env: VecEnv,
        callback: BaseCallback,
        rollout_buffer: RolloutBuffer,
        n_rollout_steps: int,
        use_masking: bool = True,
    ) -> bool:
        """
        ``MaskableA2C.collect_rollouts`` on an :class:`OptionStepsRecorder` around ``env``, which records
        each transition's option length in the buffer and makes the truncation bootstrap ``gamma ** k``.

        :param env: The training environment
        :param callback: Callback that will be called at each step
            (and at the beginning and end of the rollout)
        :param rollout_buffer: Buffer to fill with rollouts (a :class:`SemiMDPBufferMixin` buffer)
        :param n_rollout_steps: Number of decisions to collect per environment
        :param use_masking: Whether or not to use invalid action masks during training
        :return: True if function returned with at least `n_rollout_steps`
            collected, False if callback terminated rollout prematurely.
        """
        if not isinstance(rollout_buffer, SemiMDPBufferMixin):
            raise ValueError(f"Expected a SemiMDPBufferMixin rollout buffer, got {type(rollout_buffer).__name__}")
        recorder = OptionStepsRecorder(env, self, rollout_buffer, self.option_steps_key)
        return super().collect_rollouts(recorder, callback, rollout_buffer, n_rollout_steps, use_masking)
