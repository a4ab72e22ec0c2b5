"""
Advantage Actor Critic (A2C) with invalid action masking.

Neither Stable-Baselines3 nor sb3-contrib ships a maskable A2C, so :class:`MaskableA2C` combines SB3's
:class:`~stable_baselines3.A2C` update (one gradient step over the whole rollout, RMSprop by default)
with sb3-contrib's maskable policy, distribution and rollout buffer
(:class:`~sb3_contrib.common.maskable.policies.MaskableActorCriticPolicy`,
:class:`~sb3_contrib.common.maskable.buffers.MaskableRolloutBuffer`). Its public interface mirrors
:class:`~sb3_contrib.MaskablePPO`: the environment exposes ``action_masks()``, ``learn(..., use_masking=True)``
and ``predict(..., action_masks=None)``, so sb3-contrib's maskable ``evaluate_policy`` and
``MaskableEvalCallback`` work unchanged.

Methods copied from SB3 / sb3-contrib mark their changed lines with ``# MaskableA2C:`` comments.
"""

from typing import Any, ClassVar, TypeVar

import numpy as np
import torch as th
from gymnasium import spaces
from sb3_contrib.common.maskable.buffers import MaskableDictRolloutBuffer, MaskableRolloutBuffer
from sb3_contrib.common.maskable.policies import (
    MaskableActorCriticCnnPolicy,
    MaskableActorCriticPolicy,
    MaskableMultiInputActorCriticPolicy,
)
from sb3_contrib.common.maskable.utils import get_action_masks, is_masking_supported
from stable_baselines3 import A2C
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, Schedule
from stable_baselines3.common.utils import explained_variance, obs_as_tensor
from stable_baselines3.common.vec_env import VecEnv
from torch.nn import functional as F

SelfMaskableA2C = TypeVar("SelfMaskableA2C", bound="MaskableA2C")

#: Action spaces for which sb3-contrib provides a maskable distribution.
MASKABLE_ACTION_SPACES: tuple[type[spaces.Space], ...] = (
    spaces.Discrete,
    spaces.MultiDiscrete,
    spaces.MultiBinary,
)


def action_mask_sizes(action_space: spaces.Space) -> list[int]:
    """
    Number of mask entries of each categorical sub-space of a maskable action space,
    in the order sb3-contrib's maskable distributions expect them (flattened, concatenated).

    :param action_space: A ``Discrete``, ``MultiDiscrete`` or (one-dimensional) ``MultiBinary`` space
    :return: One size per sub-space, e.g. ``[9, 9]`` for ``MultiDiscrete([9, 9])``
    """
    if isinstance(action_space, spaces.Discrete):
        return [int(action_space.n)]
    if isinstance(action_space, spaces.MultiDiscrete):
        return [int(n) for n in np.asarray(action_space.nvec).flatten()]
    if isinstance(action_space, spaces.MultiBinary):
        assert isinstance(action_space.n, int), (
            f"Multi-dimensional MultiBinary({action_space.n}) action space is not supported. You can flatten it instead."
        )
        return [2] * action_space.n
    raise ValueError(f"Action masking is not supported for action space {action_space}")


def check_action_masks(action_masks: np.ndarray | th.Tensor, action_space: spaces.Space) -> None:
    """
    Check that action masks have the right size and allow at least one action, for every environment
    (batch row) and every categorical sub-space.

    sb3-contrib's ``MaskableCategorical`` replaces masked logits by ``-1e8``: a row without any valid
    action silently becomes a uniform distribution over *invalid* actions (and NaN-prone downstream),
    so this is checked where masks enter the algorithm instead.

    :param action_masks: Masks of shape ``(n_envs, sum(sub-space sizes))`` or, for a single observation,
        ``(sum(sub-space sizes),)``; any array convertible to ``bool``
    :param action_space: The action space the masks refer to
    :raises ValueError: if the size does not match the action space, or if a row allows no action
        (the message names the env / batch index and, for multi-dimensional spaces, the sub-action)
    """
    sizes = action_mask_sizes(action_space)
    mask_dims = sum(sizes)
    if isinstance(action_masks, th.Tensor):
        action_masks = action_masks.detach().cpu().numpy()
    masks = np.asarray(action_masks).astype(bool)
    if masks.size == 0 or masks.size % mask_dims != 0:
        raise ValueError(
            f"Action masks of shape {masks.shape} do not match action space {action_space}: "
            f"expected {mask_dims} entries per environment (shape (n_envs, {mask_dims}))."
        )
    masks = masks.reshape(-1, mask_dims)
    start = 0
    for sub_idx, size in enumerate(sizes):
        empty_rows = np.flatnonzero(~masks[:, start : start + size].any(axis=1))
        if empty_rows.size > 0:
            where = f", sub-action {sub_idx}" if len(sizes) > 1 else ""
            raise ValueError(
                f"Action mask allows no action for env index {int(empty_rows[0])}{where} "
                f"(all-False rows at env indices {empty_rows.tolist()}; action space {action_space}). "
                "Every environment must allow at least one action: check its action_masks() method."
            )
        start += size


class MaskableA2C(A2C):
    """
    Advantage Actor Critic (A2C) with Invalid Action Masking.

    SB3's A2C update (Paper: https://arxiv.org/abs/1602.01783) combined with sb3-contrib's maskable
    policies, distributions and rollout buffers, exposing the interface of :class:`sb3_contrib.MaskablePPO`.
    Background on Invalid Action Masking: https://arxiv.org/abs/2006.14171

    With masks that allow every action (or ``use_masking=False``) it reproduces SB3's ``A2C`` given the same
    seed, environment and hyperparameters (same layers, same initialisation, same RNG consumption).
    gSDE is not supported (maskable distributions are discrete only), hence no ``use_sde`` parameters.

    :param policy: The policy model to use (MlpPolicy, CnnPolicy, MultiInputPolicy, or a
        ``MaskableActorCriticPolicy`` subclass)
    :param env: The environment to learn from (if registered in Gym, can be str)
    :param learning_rate: The learning rate, it can be a function
        of the current progress remaining (from 1 to 0)
    :param n_steps: The number of steps to run for each environment per update
        (i.e. batch size is n_steps * n_env where n_env is number of environment copies running in parallel)
    :param gamma: Discount factor
    :param gae_lambda: Factor for trade-off of bias vs variance for Generalized Advantage Estimator.
        Equivalent to classic advantage when set to 1.
    :param ent_coef: Entropy coefficient for the loss calculation
    :param vf_coef: Value function coefficient for the loss calculation
    :param max_grad_norm: The maximum value for the gradient clipping
    :param rms_prop_eps: RMSProp epsilon. It stabilizes square root computation in denominator
        of RMSProp update
    :param use_rms_prop: Whether to use RMSprop (default) or Adam as optimizer
    :param rollout_buffer_class: Rollout buffer class to use. If ``None``, it will be automatically selected
        (``MaskableRolloutBuffer`` or ``MaskableDictRolloutBuffer``).
    :param rollout_buffer_kwargs: Keyword arguments to pass to the rollout buffer on creation.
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

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {
        "MlpPolicy": MaskableActorCriticPolicy,
        "CnnPolicy": MaskableActorCriticCnnPolicy,
        "MultiInputPolicy": MaskableMultiInputActorCriticPolicy,
    }
    policy: MaskableActorCriticPolicy  # type: ignore[assignment]
    rollout_buffer: MaskableRolloutBuffer  # type: ignore[assignment]

    def __init__(
        self,
        policy: str | type[MaskableActorCriticPolicy],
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
        normalize_advantage: bool = False,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        _init_setup_model: bool = True,
    ):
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
            use_sde=False,
            sde_sample_freq=-1,
            rollout_buffer_class=rollout_buffer_class,
            rollout_buffer_kwargs=rollout_buffer_kwargs,
            normalize_advantage=normalize_advantage,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            policy_kwargs=policy_kwargs,
            verbose=verbose,
            seed=seed,
            device=device,
            # A2C.__init__ would call OnPolicyAlgorithm._setup_model, which passes `use_sde` to the policy
            _init_setup_model=False,
        )
        if _init_setup_model:
            self._setup_model()

    def _setup_model(self) -> None:
        """
        Build the maskable rollout buffer and policy.

        Copied from ``OnPolicyAlgorithm._setup_model`` (same order: buffer, then policy, so the torch RNG
        is consumed exactly as by ``A2C``), with the maskable classes of ``MaskablePPO._setup_model``.
        """
        # MaskableA2C: A2C's constructor accepts Box action spaces, maskable distributions do not
        if not isinstance(self.action_space, MASKABLE_ACTION_SPACES):
            raise ValueError(
                f"MaskableA2C only supports {[s.__name__ for s in MASKABLE_ACTION_SPACES]} action spaces, "
                f"got {self.action_space}"
            )
        self._setup_lr_schedule()
        self.set_random_seed(self.seed)

        if self.rollout_buffer_class is None:
            if isinstance(self.observation_space, spaces.Dict):
                self.rollout_buffer_class = MaskableDictRolloutBuffer  # MaskableA2C: maskable buffers
            else:
                self.rollout_buffer_class = MaskableRolloutBuffer  # MaskableA2C: maskable buffers

        self.rollout_buffer = self.rollout_buffer_class(  # type: ignore[assignment]
            self.n_steps,
            self.observation_space,  # type: ignore[arg-type]
            self.action_space,
            device=self.device,
            gamma=self.gamma,
            gae_lambda=self.gae_lambda,
            n_envs=self.n_envs,
            **self.rollout_buffer_kwargs,
        )
        # MaskableA2C: maskable policies take no `use_sde` argument
        self.policy = self.policy_class(  # type: ignore[assignment]
            self.observation_space, self.action_space, self.lr_schedule, **self.policy_kwargs
        )
        self.policy = self.policy.to(self.device)

        # MaskableA2C: checks from MaskablePPO._setup_model
        if not isinstance(self.policy, MaskableActorCriticPolicy):
            raise ValueError("Policy must subclass MaskableActorCriticPolicy")
        if not isinstance(self.rollout_buffer, (MaskableRolloutBuffer, MaskableDictRolloutBuffer)):
            raise ValueError("Rollout buffer must be a MaskableRolloutBuffer or MaskableDictRolloutBuffer")
        # Warn when not using CPU with MlpPolicy
        self._maybe_recommend_cpu(mlp_class_name="MaskableActorCriticPolicy")  # MaskableA2C: class name

    def collect_rollouts(  # type: ignore[override]
        self,
        env: VecEnv,
        callback: BaseCallback,
        rollout_buffer: RolloutBuffer,
        n_rollout_steps: int,
        use_masking: bool = True,
    ) -> bool:
        """
        Collect experiences using the current policy and fill a ``MaskableRolloutBuffer``,
        querying the environments' ``action_masks()`` before every step.

        Copied from ``MaskablePPO.collect_rollouts``.

        :param env: The training environment
        :param callback: Callback that will be called at each step
            (and at the beginning and end of the rollout)
        :param rollout_buffer: Buffer to fill with rollouts
        :param n_rollout_steps: Number of experiences to collect per environment
        :param use_masking: Whether or not to use invalid action masks during training
        :return: True if function returned with at least `n_rollout_steps`
            collected, False if callback terminated rollout prematurely.
        :raises ValueError: if masking is requested but the env has no ``action_masks()`` method,
            or if a mask allows no action
        """
        assert isinstance(rollout_buffer, (MaskableRolloutBuffer, MaskableDictRolloutBuffer)), (
            "RolloutBuffer doesn't support action masking"
        )
        assert self._last_obs is not None, "No previous observation was provided"
        # Switch to eval mode (this affects batch norm / dropout)
        self.policy.set_training_mode(False)
        n_steps = 0
        action_masks = None
        rollout_buffer.reset()

        if use_masking and not is_masking_supported(env):
            raise ValueError(
                "Environment does not support action masking. Consider using ActionMasker wrapper"
            )

        callback.on_rollout_start()

        while n_steps < n_rollout_steps:
            with th.no_grad():
                # Convert to pytorch tensor or to TensorDict
                obs_tensor = obs_as_tensor(self._last_obs, self.device)  # type: ignore[arg-type]

                # This is the only change related to invalid action masking
                if use_masking:
                    action_masks = get_action_masks(env)
                    check_action_masks(action_masks, self.action_space)  # MaskableA2C: fail fast, not NaN

                actions, values, log_probs = self.policy(obs_tensor, action_masks=action_masks)

            actions = actions.cpu().numpy()
            new_obs, rewards, dones, infos = env.step(actions)

            self.num_timesteps += env.num_envs

            # Give access to local variables
            callback.update_locals(locals())
            if not callback.on_step():
                return False

            self._update_info_buffer(infos, dones)
            n_steps += 1

            if isinstance(self.action_space, spaces.Discrete):
                # Reshape in case of discrete action
                actions = actions.reshape(-1, 1)

            # Handle timeout by bootstraping with value function
            # see GitHub issue #633
            for idx, done in enumerate(dones):
                if (
                    done
                    and infos[idx].get("terminal_observation") is not None
                    and infos[idx].get("TimeLimit.truncated", False)
                ):
                    terminal_obs = self.policy.obs_to_tensor(infos[idx]["terminal_observation"])[0]
                    with th.no_grad():
                        terminal_value = self.policy.predict_values(terminal_obs)[0]
                    rewards[idx] += self.gamma * terminal_value

            rollout_buffer.add(
                self._last_obs,  # type: ignore[arg-type]
                actions,
                rewards,
                self._last_episode_starts,  # type: ignore[arg-type]
                values,
                log_probs,
                action_masks=action_masks,
            )
            self._last_obs = new_obs  # type: ignore[assignment]
            self._last_episode_starts = dones

        with th.no_grad():
            # Compute value for the last timestep
            # Masking is not needed here, the choice of action doesn't matter.
            # We only want the value of the current observation.
            values = self.policy.predict_values(obs_as_tensor(new_obs, self.device))  # type: ignore[arg-type]

        rollout_buffer.compute_returns_and_advantage(last_values=values, dones=dones)

        callback.update_locals(
            locals()
        )  # MaskableA2C: as OnPolicyAlgorithm.collect_rollouts (MaskablePPO omits it)

        callback.on_rollout_end()

        return True

    def predict(  # type: ignore[override]
        self,
        observation: np.ndarray | dict[str, np.ndarray],
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
        action_masks: np.ndarray | None = None,
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...] | None]:
        """
        Get the policy action from an observation (and optional hidden state).
        Includes sugar-coating to handle different observations (e.g. normalizing images).

        :param observation: the input observation
        :param state: The last hidden states (can be None, used in recurrent policies)
        :param episode_start: The last masks (can be None, used in recurrent policies)
            this correspond to beginning of episodes,
            where the hidden states of the RNN must be reset.
        :param deterministic: Whether or not to return deterministic actions.
        :param action_masks: Action masks to apply to the action distribution, shape
            ``(n_envs, mask_dims)`` or ``(mask_dims,)`` for a single observation
        :return: the model's action and the next hidden state
            (used in recurrent policies)
        :raises ValueError: if a mask allows no action
        """
        if action_masks is not None:
            check_action_masks(action_masks, self.action_space)
        return self.policy.predict(
            observation, state, episode_start, deterministic, action_masks=action_masks
        )

    def train(self) -> None:
        """
        Update policy using the currently gathered
        rollout buffer (one gradient step over whole data),
        evaluating the stored actions under the stored action masks.

        Copied from ``A2C.train``.
        """
        # Switch to train mode (this affects batch norm / dropout)
        self.policy.set_training_mode(True)

        # Update optimizer learning rate
        self._update_learning_rate(self.policy.optimizer)

        # This will only loop once (get all data in one go)
        for rollout_data in self.rollout_buffer.get(batch_size=None):
            actions = rollout_data.actions
            if isinstance(self.action_space, spaces.Discrete):
                # Convert discrete action from float to long
                actions = actions.long().flatten()

            values, log_prob, entropy = self.policy.evaluate_actions(
                rollout_data.observations,  # type: ignore[arg-type]
                actions,
                action_masks=rollout_data.action_masks,  # MaskableA2C: masks stored at collection time
            )
            values = values.flatten()

            # Normalize advantage (not present in the original implementation)
            advantages = rollout_data.advantages
            if self.normalize_advantage:
                advantages = (advantages - advantages.mean()) / (advantages.std() + 1e-8)

            # Policy gradient loss
            policy_loss = -(advantages * log_prob).mean()

            # Value loss using the TD(gae_lambda) target
            value_loss = F.mse_loss(rollout_data.returns, values)

            # Entropy loss favor exploration
            if entropy is None:
                # Approximate entropy when no analytical form
                entropy_loss = -th.mean(-log_prob)
            else:
                entropy_loss = -th.mean(entropy)

            loss = policy_loss + self.ent_coef * entropy_loss + self.vf_coef * value_loss

            # Optimization step
            self.policy.optimizer.zero_grad()
            loss.backward()

            # Clip grad norm
            th.nn.utils.clip_grad_norm_(self.policy.parameters(), self.max_grad_norm)
            self.policy.optimizer.step()

        explained_var = explained_variance(
            self.rollout_buffer.values.flatten(), self.rollout_buffer.returns.flatten()
        )

        self._n_updates += 1
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/explained_variance", explained_var)
        self.logger.record("train/entropy_loss", entropy_loss.item())
        self.logger.record("train/policy_loss", policy_loss.item())
        self.logger.record("train/value_loss", value_loss.item())
        # MaskableA2C: no "train/std" (maskable distributions have no log_std)

    def learn(  # type: ignore[override]
        self: SelfMaskableA2C,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 100,
        tb_log_name: str = "MaskableA2C",
        reset_num_timesteps: bool = True,
        use_masking: bool = True,
        progress_bar: bool = False,
    ) -> SelfMaskableA2C:
        """
        Return a trained model.

        Copied from ``MaskablePPO.learn`` (``OnPolicyAlgorithm.learn`` cannot forward ``use_masking``).

        :param total_timesteps: The total number of samples (env steps) to train on
        :param callback: callback(s) called at every step with state of the algorithm.
        :param log_interval: The number of rollouts (iterations) before logging
        :param tb_log_name: the name of the run for TensorBoard logging
        :param reset_num_timesteps: whether or not to reset the current timestep number (used in logging)
        :param use_masking: Whether or not to use invalid action masks during training
        :param progress_bar: Display a progress bar using tqdm and rich.
        :return: the trained model
        """
        iteration = 0

        total_timesteps, callback = self._setup_learn(
            total_timesteps,
            callback,
            reset_num_timesteps,
            tb_log_name,
            progress_bar,
        )

        callback.on_training_start(locals(), globals())

        assert self.env is not None

        while self.num_timesteps < total_timesteps:
            # MaskableA2C: forward use_masking
            continue_training = self.collect_rollouts(
                self.env, callback, self.rollout_buffer, self.n_steps, use_masking
            )

            if not continue_training:
                break

            iteration += 1
            self._update_current_progress_remaining(self.num_timesteps, total_timesteps)

            # Display training infos
            if log_interval is not None and iteration % log_interval == 0:
                assert self.ep_info_buffer is not None
                self.dump_logs(iteration)

            self.train()

        callback.on_training_end()

        return self
