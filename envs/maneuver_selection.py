r"""The master's options environment: maneuver selection over the driving task.

``hrl_highway/ManeuverSelection-v0`` is the semi-MDP the master policy of Duan et al. (2020) learns on.
One master step is one *option*: the master chooses a maneuver (``Discrete(3)``: 0 = driving in lane,
1 = left lane change, 2 = right lane change) from the 26 noisy indicators (``Box(26)``), and that
maneuver's frozen SP-Net (lateral, steering increments) and AP-Net (longitudinal, acceleration
increments) drive the car of the driving task at 40 Hz until the option ends:

- driving in lane (with the networks of the lane the car is in when the option starts): after
  ``lane_keeping_duration`` steps, or earlier when the car's centre leaves that lane;
- a lane change: ``lane_change_handover_steps`` after completion (the step at which the car's
  centre crosses the middle line), during which the driving-in-lane networks of the new lane drive:
  the maneuver as the lane-change scenarios train and judge it (200 steps, 5 s; 0 ends the option at
  completion and leaves the hand-over to the master's next option); earlier if the car's centre
  leaves the new lane in the hand-over; at failure: a collision or the centre crossing the far-side
  line (both end the driving task, see below); or with no completion within ``lane_change_timeout``
  steps;
- any option: when the driving task ends (terminated: destination passed, collision, off the road;
  truncated: ``duration`` steps since the reset); the master's step is then terminated / truncated.

Reward: the option's discounted return :math:`\sum_{i<k} \gamma^i r_i` over the task rewards
:math:`r_i` (SPEC section 4: +1 per step in the left lane, +0.5 in the right lane, +200 on reaching
the destination in its lane, 0 on failure; the lane rewards per ``lane_reward_interval`` steps, see
:mod:`~hrl_highway.envs.driving_task`) of its ``k`` 40 Hz steps, with ``gamma`` the config key
(0.99, the paper's). A semi-MDP learner discounts the next state's value by :math:`\gamma^k`
(``info["option_steps"]``): see :mod:`hrl_highway.agents.semi_mdp`.
The learner's reward is that return times ``reward_scale`` (1 by default; the infos keep the task's
rewards unscaled): with ``gamma`` near 1 the master's returns reach the hundreds, and A2C's entropy
weight and value-loss weight are tuned for returns of order one.

Option lengths (config, in 40 Hz steps): ``lane_keeping_duration = 40`` (1 s) lets the master
reconsider about once per second while it drives in lane, often enough to take a gap that opens
(at 20 km/h relative speed a gap changes by 5.6 m per second) and about a driver's decision time,
while an episode of 500-1000 m is still some 20-60 decisions instead of 1000-2000 primitive steps,
which is the point of the hierarchy. ``lane_change_timeout = 400`` (10 s) is about twice the
duration of a typical lane change (the stand-in needs 2.5 s in free traffic) plus time to wait
for a gap; a change that has not completed by then is stuck, and the master regains control in
the source lane (the centre never crossed the middle line) instead of waiting up to ``duration``.
With ``gamma = 0.99`` per 40 Hz step the master's horizon is about 100 steps (2.5 s), so the
+200 at a destination tens of seconds ahead weighs little until the car is near it; choose
``gamma`` (and the learner's, which must match) with that in mind.

Unavailable maneuvers (a left change in the left lane, a right change in the right lane) are masked
by :meth:`ManeuverSelectionEnv.action_masks`; an unavailable one that is chosen anyway (an unmasked
learner, an env checker) is driven as driving in lane, as highway-env's meta-actions do with a lane
change towards a missing lane, and reported as ``info["maneuver_available"] = False``. It is not
punished.

Safety mask (beyond the paper, config ``mask: safe``): a lane change is also masked while the target
lane's gaps fail MOBIL's safety criterion (:mod:`~hrl_highway.envs.lane_change_safety`), the way safe
RL for lane changing masks actions (Mirchevska et al. 2018; Krasowski et al. 2020); ``mask: lanes`` (the
default of the env and of ``configs/paper.yaml``) is the paper's. Destination approach (beyond the paper,
config ``destination_approach``, 0 = off): within that many metres of the destination the master may only
head for the destination's lane, as a route planner constrains the lanes before an exit; the safety mask still
decides when the change back may start, allowing the ego car, which comes from the faster lane, to brake up to
config ``approach_ego_braking`` behind its new leader (the new follower's bound stays MOBIL's). Every lane-change option reports what
it did to its new neighbours: ``info["follower_max_braking"]``, ``min_time_gap_behind_s``,
``min_time_gap_ahead_s`` and ``courteous``.

Composition: the env owns a :class:`~hrl_highway.envs.driving_task.DrivingTaskEnv` (``env.task``)
built from the driving task's config keys, which this env accepts flat beside its own; it shares the
env's random generator, so ``reset(seed=...)`` fixes traffic, start, destination and sensing noise.
Each 40 Hz step draws one noisy sensor reading: the maneuver networks observe their subsets of it,
and the reading after an option's last step is the master's observation.

Maneuver policies (config ``maneuver_policies``, required): a dict stage -> callable(observation dict) -> action
with the four stages of :data:`~hrl_highway.envs.registry.MANEUVER_STAGES`, the observation dict holding the
stage's networks' ``"lateral"`` and ``"longitudinal"`` inputs: trained networks
(:func:`hrl_highway.agents.policy_store.load_maneuver_policies`, a run folder's or, without one, the shipped
ones, each stage a :class:`~hrl_highway.agents.policy_store.ManeuverNetworks` run by numpy) or stand-ins such as
:func:`~hrl_highway.envs.controllers.stand_in_policies`. The env opens no files: a path is refused, naming the
loader. There is no default (``None`` is refused at construction, naming the ways to get policies): the maneuvers
are the master's actions, so an options env quietly falling back to stand-ins (or to the shipped networks) where
other policies were meant would train or evaluate a master on another semi-MDP. The lane changes' hand-over, which
only judges how a change ends, does default to a rule-based driver (:mod:`~hrl_highway.envs.lane_change`).
A hand-written master to drive this env, :class:`~hrl_highway.envs.controllers.RuleBasedMaster`, is there too.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from hrl_highway.envs import registry
from hrl_highway.envs import validation as check
from hrl_highway.envs.driving_task import DrivingTaskEnv
from hrl_highway.envs.indicators import SUBSETS, box, network_input
from hrl_highway.envs.lane_change import LaneChangeEnv
from hrl_highway.envs.lane_change_safety import (
    MASK_TIME_GAP,
    MAX_BRAKING_IMPOSED,
    LaneChangeCourtesy,
    gap_acceptable,
)
from hrl_highway.envs.policy_requests import PolicyRequest, StepRequests, drive
from hrl_highway.envs.road import LANE_NAMES, LEFT, RIGHT

MANEUVERS = registry.MANEUVERS
#: master actions, the paper's maneuvers: their indices in the registry's :data:`~hrl_highway.envs.registry.MANEUVERS`
DRIVING_IN_LANE, LEFT_LANE_CHANGE, RIGHT_LANE_CHANGE = (
    MANEUVERS.index(name) for name in ("driving_in_lane", "left_lane_change", "right_lane_change"))

#: how an option ended (``info["option_end"]``)
COMPLETED, TIMEOUT, DURATION, LEFT_LANE, TERMINATED, TRUNCATED = (
    "completed", "timeout", "duration", "left_lane", "terminated", "truncated",
)

ManeuverPolicy = Callable[[dict[str, np.ndarray]], Any]
#: the stages config ``maneuver_policies`` has a policy for
MANEUVER_STAGES = registry.MANEUVER_STAGES
#: what config ``maneuver_policies`` allows, in words
MANEUVER_POLICIES = (f"a dict stage -> callable(observation dict) -> action with the stages {list(MANEUVER_STAGES)}: "
                     "trained networks, hrl_highway.agents.policy_store.load_maneuver_policies(folder) (a run "
                     "folder's; without one, the shipped ones), or stand-ins, "
                     "hrl_highway.envs.controllers.stand_in_policies()")


def _maneuver_policies_rule(key: str, value: Any) -> None:
    """The rule of config ``maneuver_policies``; ``None``, the default, passes it (a profile's env config leaves the
    policies to the pipeline) and is refused at construction (:meth:`ManeuverSelectionEnv.configure`)."""
    check.not_a_file(key, value, "a dict stage -> policy", "hrl_highway.agents.policy_store.load_maneuver_policies(folder)")
    if value is None:
        return
    if not isinstance(value, Mapping):
        raise check.RuleError(key, value, MANEUVER_POLICIES)
    missing = [s for s in MANEUVER_STAGES if s not in value]
    unknown = sorted(str(s) for s in value if s not in MANEUVER_STAGES)
    if missing or unknown:
        raise ValueError(
            f"config key {key!r}: the dict must have exactly the stages {list(MANEUVER_STAGES)}; "
            f"missing {missing}, unknown {unknown}"
        )
    for stage in MANEUVER_STAGES:
        if not callable(value[stage]):
            raise ValueError(
                f"config key {key!r}: stage {stage!r} got {value[stage]!r}, allowed: a callable from the "
                f"observation dict to an action"
            )


def _gamma_rule(key: str, value: Any) -> None:
    if not check.is_number(value) or not 0.0 < value <= 1.0:
        raise ValueError(f"config key {key!r}: got {value!r}, allowed: a number in (0, 1]")


# ---------------------------------------------------------------------- the options env
class ManeuverSelectionEnv(gym.Env):
    """``hrl_highway/ManeuverSelection-v0``: the master's choice of maneuver, one option per step.

    :param config: highway-env style configuration: the keys of :meth:`default_config`, that is this env's
        own keys and the driving task's (:class:`~hrl_highway.envs.driving_task.DrivingTaskEnv`)
    :param render_mode: ``None``, ``"rgb_array"`` or ``"human"``, rendering the driving task
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 40}
    #: this env's own config keys; all others belong to the driving task
    OWN_KEYS = ("maneuver_policies", "lane_keeping_duration", "lane_change_timeout", "lane_change_handover_steps",
                "gamma", "reward_scale", "mask", "mask_opening_time_gap", "destination_approach",
                "approach_ego_braking", "approach_opening_time_gap")
    #: values of config ``mask``: the paper's lane availability, or that and the gap-acceptance test
    MASKS = ("lanes", "safe")

    def __init__(self, config: dict | None = None, render_mode: str | None = None) -> None:
        super().__init__()
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of {self.metadata['render_modes']}, got {render_mode!r}")
        self.render_mode = render_mode
        self.metadata = dict(self.metadata)
        self._record_video_wrapper = None
        #: called after every 40 Hz step inside an option as ``observer(task, stage, reward)`` (the driving
        #: task after the step, the stage driving, the step's task reward): evaluations trace with it
        self.step_observer: Callable[[DrivingTaskEnv, str, float], None] | None = None
        self.policies: dict[str, ManeuverPolicy] = {}
        self.config = self.default_config()
        self.task: DrivingTaskEnv | None = None
        self.configure(config)
        self._noisy = self.task.noisy_indicators()

    # ------------------------------------------------------------------ configuration
    @classmethod
    def default_config(cls) -> dict:
        config = DrivingTaskEnv.default_config()
        config.update(
            {
                "maneuver_policies": None,  # dict stage -> callable, required (None is refused at construction)
                "lane_keeping_duration": 40,  # [steps] 1 s of driving in lane per master decision
                "lane_change_timeout": 400,  # [steps] 10 s, then an unfinished lane change ends
                # [steps] the new lane's driving in lane after completion: the lane-change scenarios' 200 (5 s)
                "lane_change_handover_steps": LaneChangeEnv.default_config()["handover_steps"],
                "gamma": 0.99,  # [-] per 40 Hz step, discount of the option's return (the master learner's)
                "reward_scale": 1.0,  # [-] factor on the option's return (the learner's reward); infos stay unscaled
                # which lane changes action_masks() allows: "lanes" (the paper: the one towards the other lane)
                # or "safe" (that one only if it passes MOBIL's safety criterion, lane_change_safety.gap_acceptable)
                "mask": "lanes",
                # [s] with mask "safe", the smallest time gap accepted where the gap opens (behind a new follower
                # slower than the ego car, ahead of a new leader faster than it); elsewhere 1 s (beyond the paper)
                "mask_opening_time_gap": MASK_TIME_GAP,
                # [m] within this distance of the destination the master may only head for the destination's
                # lane: a change away from it is masked, and so is driving in lane while the change towards it is
                # allowed (a route planner's lane constraint, beyond the paper); 0 = off (the paper)
                "destination_approach": 0.0,
                # [m/s^2] within the approach, the mask: safe bound on the ego car's own braking behind its new
                # leader for the change towards the destination's lane (elsewhere MOBIL's 2; the new follower's
                # bound stays 2): the ego car comes from the faster lane and may brake harder to get back
                "approach_ego_braking": MAX_BRAKING_IMPOSED,
                # [s] within the approach, the mask: safe's opening time gap for the change towards the destination's
                # lane (behind a new follower slower than the ego car, ahead of a new leader faster than it);
                # None: mask_opening_time_gap, as for every other change
                "approach_opening_time_gap": None,
            }
        )
        return config

    @classmethod
    def config_rules(cls) -> dict[str, check.Rule]:
        rules = DrivingTaskEnv.config_rules()
        rules.update(
            {
                "maneuver_policies": _maneuver_policies_rule,
                "lane_keeping_duration": check.integer(1),
                "lane_change_timeout": check.integer(1),
                "lane_change_handover_steps": check.integer(0),
                "gamma": _gamma_rule,
                "reward_scale": check.number(0.0, strict_minimum=True),
                "mask": check.choice(*cls.MASKS),
                "mask_opening_time_gap": check.number(0.0),
                "destination_approach": check.number(0.0),
                "approach_ego_braking": check.number(0.0),
                "approach_opening_time_gap": check.optional(check.number(0.0), "mask_opening_time_gap"),
            }
        )
        return rules

    def configure(self, config: dict | None) -> None:
        """Update the configuration (validated; takes effect at once, the next step needs a reset).

        :param config: keys to change
        :raises ValueError: naming the key, for unknown keys and bad values, and for no ``maneuver_policies``
        """
        merged = dict(self.config)
        if config:
            merged.update(config)
        check.validate(merged, self.config_rules(), type(self).__name__)
        policies = merged["maneuver_policies"]
        if policies is None:
            raise check.RuleError("maneuver_policies", None, MANEUVER_POLICIES)
        task_config = {key: value for key, value in merged.items() if key not in self.OWN_KEYS}
        task = DrivingTaskEnv(config=task_config, render_mode=self.render_mode)  # validates the task's keys
        self.policies = {stage: policies[stage] for stage in MANEUVER_STAGES}
        if self.task is not None:
            self.task.close()
        self.task, self.config = task, merged
        if self._record_video_wrapper is not None:
            self.task.set_record_video_wrapper(self._record_video_wrapper)
        self._stage_index = {stage: tuple(SUBSETS[s] for s in registry.STAGES[stage].networks)
                             for stage in MANEUVER_STAGES}
        self.observation_space = box(SUBSETS["master"], task.bounds_low, task.bounds_high, merged["noise_scale"])
        self.action_space = spaces.Discrete(len(MANEUVERS))

    @property
    def option_gamma(self) -> float:
        """Discount per 40 Hz step of the option returns (config ``gamma``); a semi-MDP learner must use
        the same (:class:`~hrl_highway.agents.semi_mdp.SemiMDPMaskableA2C` checks it)."""
        return float(self.config["gamma"])

    # ------------------------------------------------------------------ masks, observations
    def action_masks(self) -> np.ndarray:
        """Available maneuvers: driving in lane always, a left change in the right lane, a right change in the
        left lane; with config ``mask: safe``, a lane change only while the target lane's gaps pass MOBIL's
        safety criterion (:func:`~hrl_highway.envs.lane_change_safety.gap_acceptable`, on the noise-free state:
        a safety layer beside the master, as the lane availability itself is exact). Within config
        ``destination_approach`` metres of the destination, a change away from the destination's lane is
        masked, and driving in lane is masked whenever the change towards it is allowed: the master takes the
        first gap back (at least one maneuver stays allowed); for that change the ego car may need to brake up
        to config ``approach_ego_braking`` behind its new leader."""
        task = self.task
        lane = task.current_lane()
        target = LEFT if lane == RIGHT else RIGHT
        masks = np.array([True, lane == RIGHT, lane == LEFT], dtype=bool)
        towards_other = LEFT_LANE_CHANGE if lane == RIGHT else RIGHT_LANE_CHANGE
        approach = self.config["destination_approach"]
        in_approach = approach > 0.0 and task.destination_x - task.vehicle.x <= approach
        if self.config["mask"] == "safe":
            returning = in_approach and target == task.destination_lane
            bound = self.config["approach_ego_braking"] if returning else MAX_BRAKING_IMPOSED
            opening = self.config["mask_opening_time_gap"]
            if returning and self.config["approach_opening_time_gap"] is not None:
                opening = self.config["approach_opening_time_gap"]
            masks[towards_other] &= gap_acceptable(task, target, ego_braking_bound=bound, opening_time_gap=opening)
        if in_approach:
            if lane == task.destination_lane:
                masks[towards_other] = False
            elif masks[towards_other]:
                masks[DRIVING_IN_LANE] = False
        return masks

    def indicators(self) -> dict[str, float]:
        """The 26 noise-free indicators of the driving task, keyed by the state table's names."""
        return self.task.indicators()

    def _observation(self) -> np.ndarray:
        return network_input(self._noisy, SUBSETS["master"])

    # ------------------------------------------------------------------ gymnasium API
    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        """Reset the driving task with this env's random generator.

        :param seed: seed of the env's random generator (traffic, start, destination, noise)
        :param options: ``{"config": {...}}`` reconfigures first, as in highway-env
        """
        super().reset(seed=seed)
        if options and "config" in options:
            self.configure(options["config"])
        self.task.np_random = self.np_random  # one random stream for everything
        _, info = self.task.reset()
        self._noisy = self.task.noisy_indicators()
        return self._observation(), info

    #: every step asks the maneuvers' networks for its 40 Hz actions (:meth:`step_requests`)
    MAKES_REQUESTS = True
    #: a step's result computed ahead with other envs' requests batched (:func:`hrl_highway.agents.vec_env.prepare_steps`),
    #: returned by the next ``step``
    prepared_step: tuple | None = None

    def step(self, action) -> tuple[np.ndarray, float, bool, bool, dict]:
        """Run the chosen maneuver's option to its end: :meth:`step_requests` driven here, each network action
        computed when asked (:func:`~hrl_highway.envs.policy_requests.drive`); or the result
        :func:`~hrl_highway.agents.vec_env.prepare_steps` computed for this action with the requests of other
        envs batched.

        :param action: the master's choice, an integer in 0..2
        :return: as :meth:`step_requests`
        """
        prepared, self.prepared_step = self.prepared_step, None
        if prepared is not None:
            return prepared
        return drive(self.step_requests(action))

    def step_requests(self, action) -> StepRequests:
        """Run the chosen maneuver's option to its end, as a generator that yields a
        :class:`~hrl_highway.envs.policy_requests.PolicyRequest` for every 40 Hz step's maneuver action and is sent
        that action.

        :param action: the master's choice, an integer in 0..2
        :return: observation after the option, its discounted return (times ``reward_scale``), terminated, truncated, info: the driving
            task's info after the option's last step (``speed``, ``crashed``, ``lane_departure``, ``lane``,
            ``reached_destination``; ``rewards`` and ``action`` of that last step) plus ``option_steps`` (k),
            ``option_rewards`` (the k task rewards), ``option_return_undiscounted``, ``option_end`` (one of
            ``completed``, ``timeout``, ``duration``, ``left_lane``, ``terminated``, ``truncated``),
            ``handover_steps`` (of the k, those driven after a lane change's completion),
            ``maneuver`` (the stage that drove), ``master_action`` and ``maneuver_available``
        :raises ValueError: for an action outside ``Discrete(3)``
        """
        if np.ndim(action) > 1 or np.size(action) != 1:
            raise ValueError(f"action must be one integer in 0..{len(MANEUVERS) - 1}, got {action!r}")
        choice = int(np.asarray(action).reshape(-1)[0])
        if choice != np.asarray(action).reshape(-1)[0] or not 0 <= choice < len(MANEUVERS):
            raise ValueError(f"action must be one integer in 0..{len(MANEUVERS) - 1}, got {action!r}")
        task = self.task
        available = bool(self.action_masks()[choice])
        maneuver = choice if available else DRIVING_IN_LANE
        lane = task.current_lane()
        if maneuver == DRIVING_IN_LANE:
            stage, target, limit = registry.lane_keeping_stage(LANE_NAMES[lane]), lane, self.config["lane_keeping_duration"]
        else:
            target = LEFT if maneuver == LEFT_LANE_CHANGE else RIGHT
            stage, limit = registry.lane_change_stage(LANE_NAMES[target]), self.config["lane_change_timeout"]
        policy = self.policies[stage]
        lateral_index, longitudinal_index = self._stage_index[stage]
        gamma = self.config["gamma"]
        rewards: list[float] = []
        noisy = self._noisy
        terminated = truncated = False
        end = None
        inner_action = None
        completed_at: int | None = None  # steps driven when a lane change completed; its hand-over follows
        handover = self.config["lane_change_handover_steps"]
        courtesy = LaneChangeCourtesy(target) if maneuver != DRIVING_IN_LANE else None
        while end is None:
            inner_action = yield PolicyRequest(
                policy,
                {"lateral": network_input(noisy, lateral_index), "longitudinal": network_input(noisy, longitudinal_index)},
            )
            terminated, truncated = task.drive_step(inner_action)
            if courtesy is not None:
                courtesy.update(task)
            rewards.append(task.task_reward())
            if self.step_observer is not None:
                self.step_observer(task, stage, rewards[-1])
            noisy = task.noisy_indicators()
            if terminated:
                end = TERMINATED
            elif truncated:
                end = TRUNCATED
            elif completed_at is not None:  # the new lane's driving in lane after a completed change
                if task.current_lane() != target:
                    end = LEFT_LANE
                elif len(rewards) - completed_at == handover:
                    end = COMPLETED
            elif maneuver == DRIVING_IN_LANE and task.current_lane() != lane:
                end = LEFT_LANE
            elif maneuver != DRIVING_IN_LANE and task.current_lane() == target:
                completed_at = len(rewards)
                if handover == 0:
                    end = COMPLETED
                else:
                    handover_stage = registry.STAGES[stage].handover
                    policy = self.policies[handover_stage]
                    lateral_index, longitudinal_index = self._stage_index[handover_stage]
            elif len(rewards) >= limit:
                end = TIMEOUT if maneuver != DRIVING_IN_LANE else DURATION
            if end is None:
                self._render_option_frame()
        self._noisy = noisy
        k = len(rewards)
        discounted = float(np.dot(gamma ** np.arange(k), rewards)) * self.config["reward_scale"]
        info = task.step_info(inner_action)
        info.update(
            {
                "option_steps": k,
                "option_return_undiscounted": float(sum(rewards)),
                "option_rewards": rewards,
                "option_end": end,
                "handover_steps": 0 if completed_at is None else k - completed_at,
                "maneuver": stage,
                "master_action": choice,
                "maneuver_available": available,
            }
        )
        if courtesy is not None:  # what the lane change (and its hand-over) did to its new neighbours
            info.update(courtesy.as_info())
        if self.render_mode == "human":
            self.render()
        return self._observation(), discounted, terminated, truncated, info

    # ------------------------------------------------------------------ rendering
    def render(self) -> np.ndarray | None:
        """The driving task's frame (``rgb_array``) or window (``human``)."""
        if self.render_mode is None:
            gym.logger.warn("render() without a render_mode: pass render_mode='rgb_array' or 'human' at construction")
            return None
        return self.task.render()

    def set_record_video_wrapper(self, wrapper: gym.wrappers.RecordVideo) -> None:
        """highway-env's hook: with it, the frames of every 40 Hz step of an option are recorded too."""
        self._record_video_wrapper = wrapper
        self.task.set_record_video_wrapper(wrapper)
        self.metadata["render_fps"] = self.task.metadata["render_fps"]
        wrapper.frames_per_sec = self.metadata["render_fps"]

    def _render_option_frame(self) -> None:
        """A frame of a step inside an option (its last step is rendered by the caller, as in highway-env)."""
        if self.render_mode is None:
            return
        wrapper = self._record_video_wrapper
        if wrapper is not None:
            if getattr(wrapper, "recording", False):
                # private, as highway-env itself calls it (highway_env/envs/common/abstract.py,
                # AbstractEnv._automatic_rendering): gymnasium's RecordVideo has no public call that captures a
                # frame between two env steps
                wrapper._capture_frame()
        elif self.render_mode == "human":
            self.task.render()

    def close(self) -> None:
        if self.task is not None:
            self.task.close()
