"""Left and right lane changes, handing over to a driving-in-lane policy after completion.

The ego car starts in the source lane (right for a left change, left for a right change).
Completion is the moment its centre crosses the middle line; from then on the driving-in-lane
policy of the new lane drives for ``handover_steps`` steps inside the same env step. The change is a
success if in those steps the car neither collides nor crosses a line of its new lane, else a failure;
either way the episode ends there.

The hand-over's policy is config ``handover_policy``: a callable from the driving-in-lane observation (a
``{"lateral", "longitudinal"}`` dict) to an action, such as trained networks
(:func:`hrl_highway.agents.policy_store.load_handover_policy`: a run folder's or the shipped ones), or ``None``
(the default): the rule-based :class:`~hrl_highway.envs.controllers.LaneKeepingController` of the new lane. The
env opens no files (a path is refused, naming the loader). ``None`` is the controller rather than the shipped
networks because the hand-over only judges whether the car drives on safely in its new lane, which a rule-based
driver judges as well: the env works without files, as highway-env's scenarios do with their rule-based traffic,
and the pipeline gives each lane change its run's own networks.

Rewards (SPEC section 4), lateral and longitudinal alike: +100 on success, -100 on failure —
the handover failing, a collision before completion, or the centre crossing the far-side line
(the outer edge of the source lane) before completion — and -0.5 for every other step. Both
networks observe the lane change's 17 indicators. Beyond the paper, config ``completion_acceleration_cost`` lowers
the longitudinal reward of the last step after completion by that much per m/s^2 of the acceleration state the change
hands over.
"""

from __future__ import annotations

from collections.abc import Generator
from typing import Any

from hrl_highway.envs import registry
from hrl_highway.envs import validation as check
from hrl_highway.envs.controllers import LaneKeepingController
from hrl_highway.envs.highway import IndicatorObservation, TwoLaneHighwayEnv
from hrl_highway.envs.lane_change_safety import LaneChangeCourtesy, gap_acceptable
from hrl_highway.envs.policy_requests import PolicyRequest, StepRequests, drive
from hrl_highway.envs.road import LANE_NAMES, LEFT, RIGHT

RUNNING, SUCCESS, FAILURE = "running", "success", "failure"


#: what config ``handover_policy`` allows, in words
HANDOVER_POLICIES = "None (the rule-based LaneKeepingController) or a callable from observation to action"


def _handover_rule(key: str, value: Any) -> None:
    check.not_a_file(key, value, "a policy", "hrl_highway.agents.policy_store.load_handover_policy(stage, folder)")
    if value is not None and not callable(value):
        raise check.RuleError(key, value, HANDOVER_POLICIES)


class LaneChangeEnv(TwoLaneHighwayEnv):
    """A lane change from ``SOURCE_LANE`` to ``TARGET_LANE`` (subclasses set both)."""

    SOURCE_LANE: int = RIGHT
    TARGET_LANE: int = LEFT
    MAKES_REQUESTS = True  # the hand-over's driving-in-lane networks

    @classmethod
    def default_config(cls) -> dict:
        config = super().default_config()
        config.update(
            {
                # the new lane's driving-in-lane policy: a callable(obs) -> action, or None: the rule-based
                # LaneKeepingController
                "handover_policy": None,
                "handover_steps": 200,  # [steps] 5 s judged after completion
                # beyond the paper: a success must also be courteous (lane_change_safety: the new follower never
                # brakes harder than 2 m/s^2, no time gap under 0.5 s, from the start to the hand-over's end)
                "courteous_success": False,
                # beyond the paper: the episode starts only where the master's safety mask would allow this change
                # (lane_change_safety.gap_acceptable on the target lane); traffic is redrawn until it does
                "start_in_acceptable_gap": False,
                # beyond the paper: the ego car starts up to this far left or right of its lane's centre (uniform), as a
                # driving-in-lane policy hands it over in a task; 0: on the centre line
                "start_offset": 0.0,  # [m]
                # beyond the paper: the longitudinal reward of the step that ends the episode after completion is
                # lowered by this much per m/s^2 of the acceleration state at completion (its absolute value), so that
                # the change hands over an acceleration the new lane's policy can take (docs/decisions.md#d33);
                # 0: the paper's reward
                "completion_acceleration_cost": 0.0,  # [reward per m/s^2]
            }
        )
        return config

    @classmethod
    def config_rules(cls) -> dict[str, check.Rule]:
        rules = super().config_rules()
        rules["handover_policy"] = _handover_rule
        rules["handover_steps"] = check.integer(1)
        rules["courteous_success"] = check.boolean()
        rules["start_in_acceptable_gap"] = check.boolean()
        rules["start_offset"] = check.number(0.0, 1.0)
        rules["completion_acceleration_cost"] = check.number(0.0, 100.0)
        return rules

    @property
    def networks(self) -> tuple[str, str]:
        return self.stage.networks

    @property
    def stage(self) -> registry.Stage:
        """The registry's entry of this lane change."""
        return registry.STAGES[registry.lane_change_stage(LANE_NAMES[self.TARGET_LANE])]

    def _start_lane(self) -> int:
        return self.SOURCE_LANE

    #: redraws of the scene at most when ``start_in_acceptable_gap`` (then the last draw is kept)
    MAX_START_DRAWS = 100

    def _reset(self) -> None:
        super()._reset()
        draws = 1
        while (self.config["start_in_acceptable_gap"] and draws < self.MAX_START_DRAWS
               and not gap_acceptable(self, self.TARGET_LANE)):
            super()._reset()
            draws += 1
        self.start_draws = draws
        offset = self.config["start_offset"]
        if offset > 0.0:  # drawn only then, so that the scenes without it stay those of before
            ego = self.vehicle
            ego.y += float(self.np_random.uniform(-offset, offset))
            ego._sync()
            self.refresh()
        policy = self.config["handover_policy"]
        self.handover_policy = policy if policy is not None else LaneKeepingController(
            LANE_NAMES[self.TARGET_LANE], lane_width=self.config["lane_width"])
        self._handover_observation = IndicatorObservation(self, *registry.STAGES[self.stage.handover].networks)
        self.status = RUNNING
        self.completed = False
        self.completion_acceleration = 0.0
        self.handover_steps_driven = 0
        self.far_side_crossing = False
        self.courtesy = LaneChangeCourtesy(self.TARGET_LANE)

    def _crossed_middle(self) -> bool:
        y, y_mid = self.vehicle.y, self.road.line_y[1]
        return y < y_mid if self.TARGET_LANE == LEFT else y > y_mid

    def _crossed_far_side(self) -> bool:
        y_left, _, y_right = self.road.line_y
        return self.vehicle.y > y_right if self.TARGET_LANE == LEFT else self.vehicle.y < y_left

    def _advance(self) -> None:
        super()._advance()
        self.courtesy.update(self)  # every step of the change and of its hand-over

    def _simulate(self, action=None) -> None:
        drive(self._simulation(action))

    def _simulation(self, action) -> StepRequests:
        super()._simulate(action)
        if self.status != RUNNING:
            return
        if self.vehicle.crashed:
            self.status = FAILURE
        elif self._crossed_far_side():
            self.far_side_crossing = True
            self.status = FAILURE
        elif self._crossed_middle():
            self.completed = True
            self.completion_acceleration = self.vehicle.acceleration
            safe = yield from self._hand_over()
            courteous = self.courtesy.courteous or not self.config["courteous_success"]
            self.status = SUCCESS if safe and courteous else FAILURE

    def _hand_over(self) -> Generator[PolicyRequest, Any, bool]:
        """Let the driving-in-lane policy of the new lane drive, asking for its actions
        (:class:`~hrl_highway.envs.policy_requests.PolicyRequest`); return True if it stays safe."""
        for _ in range(self.config["handover_steps"]):
            self._automatic_rendering()  # the state before this step; the caller renders the last one
            action = yield PolicyRequest(self.handover_policy, self._handover_observation.observe())
            self.action_type.act(action)
            self._advance()
            self.handover_steps_driven += 1
            if self.vehicle.crashed or self.crossed_lane_lines(self.TARGET_LANE):
                return False
        return True

    def lane_departure(self) -> bool:
        if self.completed:
            return self.crossed_lane_lines(self.TARGET_LANE)
        return self.far_side_crossing

    def _rewards(self, action) -> dict[str, float]:
        r = {RUNNING: -0.5, SUCCESS: 100.0, FAILURE: -100.0}[self.status]
        handed_over = r if not self.completed else r - self.config["completion_acceleration_cost"] * abs(
            self.completion_acceleration)
        return {"lateral": r, "longitudinal": handed_over}

    def _is_terminated(self) -> bool:
        return self.status != RUNNING

    def _info(self, obs, action=None) -> dict:
        info = super()._info(obs, action)
        info["completed"] = self.completed
        if self.status != RUNNING or self._is_truncated():
            info["success"] = self.status == SUCCESS
            info.update(self.courtesy.as_info())  # what the change did to its new neighbours
        return info


class LaneChangeLeftEnv(LaneChangeEnv):
    """``hrl_highway/LaneChangeLeft-v0``: from the right (low-speed) lane to the left lane."""

    SOURCE_LANE, TARGET_LANE = RIGHT, LEFT


class LaneChangeRightEnv(LaneChangeEnv):
    """``hrl_highway/LaneChangeRight-v0``: from the left (high-speed) lane to the right lane."""

    SOURCE_LANE, TARGET_LANE = LEFT, RIGHT
