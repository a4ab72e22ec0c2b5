"""The driving task at the actuator level, for the non-hierarchical baseline.

The ego car starts in a random lane (config ``start_lane``) at a random speed within that
lane's limits; the destination is ``destination_distance`` ahead on ``destination_lane``.
Task reward (SPEC section 4): +1 per step in the high-speed (left) lane, +0.5 in the low-speed
(right) lane, +200 when the car's centre passes the destination in the destination lane; 0 and
terminal when it passes the destination in the other lane, collides or leaves the road.

The lane rewards are per ``lane_reward_interval`` 40 Hz steps (config; 1 by default: per step, each 40 Hz
step earns ``1 / lane_reward_interval`` or half that). The paper does not say which step its "+1 at each step"
counts for the master, whose own step is a maneuver decision; per 40 Hz step, the lane rewards of a task
(about 1200) outweigh the +200 so much that the reward-optimal master gives up the destination rather than
leave the high-speed lane early enough (measured with rule-based masters, docs/decisions.md#d15), which
contradicts the paper's results; per second (``lane_reward_interval = 40``, the master's driving-in-lane
decision period) the +200 decides and the high-speed lane is still worth twice the low-speed one.

With ``lane_reward_distance`` > 0 (config, metres; 0 by default) the lane rewards are per that many metres
driven along the road instead (each 40 Hz step earns its progress over ``lane_reward_distance``, or half that):
per unit of time, a policy that sets its own speed (the flat baseline's) earns most by dawdling in the
high-speed lane until ``duration`` truncates the task (at 10 km/h the left lane's 125 s earn 500 per 10 steps,
reaching a destination 900 m ahead at 110 km/h 30 s of lane rewards and the +200); per metre, the lane rewards
of a task are bounded by its distance and speed only brings them sooner.

Destination shaping (config ``destination_shaping`` = w, 0 by default, beyond the paper): the learners' reward
parts (``info["rewards"]``, what :class:`~hrl_highway.agents.maneuver_a2c.ManeuverA2C` learns from) add
potential-based shaping (Ng, Harada & Russell 1999) ``gamma * phi(s') - phi(s)`` with
``phi = w * max(0, 1 - D_D / destination_shaping_range)`` in the destination's lane and 0 elsewhere or at the end
(``gamma`` = config ``shaping_gamma``, the learner's discount). It rewards reaching the destination's lane in time
without changing which policies are optimal; the scalar reward stays the task reward. Measured on the flat
baseline, which drives the task at the actuator level: without it, the flat policy learned to drive at the
high-speed lane's speeds but stayed in that lane and passed destinations in the low-speed lane
(docs/decisions.md#d18).

Lane centring (config ``centring`` = c, 0 by default, beyond the paper): the lateral network's reward part adds
``-c * (offset / half lane width)^2`` per 40 Hz step, the offset from the centre of the lane the car is in. The
task reward pays the high-speed lane by where the car's centre is, so without it a policy that straddles the
middle line with its centre just left of it earns the high-speed lane's reward while it hedges; measured on the
flat baseline (docs/decisions.md#d18) and on driving in lane (docs/decisions.md#d3).

Both networks observe all 26 indicators and both learn from the task reward, so
``info["rewards"] = {"lateral": r, "longitudinal": r}``; the scalar reward is the task reward
``r`` itself (the one exception to "the scalar is the sum of the parts", which would count
the task reward twice).

Observation (config ``observation``): ``"pair"`` (default) is the scenarios' ``Dict(lateral=Box, longitudinal=Box)``,
one input per network of a pair; ``"single"`` is one ``Box`` of the 26 indicators (the same values as either entry
of the pair's), for a single network that decides both increments (``MultiDiscrete([9, 9])``), as SB3's ``PPO``
learns it for the flat baseline (docs/decisions.md#d21).
"""

from __future__ import annotations

from hrl_highway.envs import validation as check
from hrl_highway.envs.highway import SingleIndicatorObservation, TwoLaneHighwayEnv
from hrl_highway.envs.road import LEFT

#: the values of config ``observation``: one input per network of a pair, or one input for a single network
OBSERVATIONS = ("pair", "single")


class DrivingTaskEnv(TwoLaneHighwayEnv):
    """``hrl_highway/DrivingTask-v0``: reach the destination fast and safely."""

    DESTINATION_PASSED_BOUND = -5.0  # [m] the episode ends within one step (about 1 m) past the destination

    @classmethod
    def default_config(cls) -> dict:
        config = super().default_config()
        config["lane_reward_interval"] = 1  # [steps] the lane rewards +1 / +0.5 are per this many 40 Hz steps
        config["lane_reward_distance"] = 0.0  # [m] if > 0, per this many metres driven instead (the interval unused)
        config["destination_shaping"] = 0.0  # [-] w, the potential in the destination's lane at the destination; 0 = off
        config["destination_shaping_range"] = 500.0  # [m] the potential grows from 0 this far before the destination
        config["shaping_gamma"] = 0.99  # [-] per step, the discount of the shaping term (the learner's)
        config["centring"] = 0.0  # [-] per step, weight of the lateral part's lane-centring penalty; 0 = off
        config["observation"] = "pair"  # "pair" (one input per network) | "single" (one Box for one network)
        return config

    @classmethod
    def config_rules(cls) -> dict[str, check.Rule]:
        rules = super().config_rules()
        rules["lane_reward_interval"] = check.integer(1)
        rules["lane_reward_distance"] = check.number(0.0)
        rules["destination_shaping"] = check.number(0.0)
        rules["destination_shaping_range"] = check.number(0.0, strict_minimum=True)
        rules["shaping_gamma"] = check.number(0.0, 1.0)
        rules["centring"] = check.number(0.0)
        rules["observation"] = check.choice(*OBSERVATIONS)
        return rules

    def define_spaces(self) -> None:
        super().define_spaces()
        if self.config["observation"] == "single":  # both networks' subset is the same: all 26 indicators
            self.observation_type = SingleIndicatorObservation(self, self.networks[0])
            self.observation_space = self.observation_type.space()

    def _reset(self) -> None:
        super()._reset()
        self.progress = 0.0  # [m] along the road in the last step
        self.shaping = 0.0  # the last step's shaping term
        self._potential = self.destination_potential()

    def destination_potential(self) -> float:
        """phi(s) of the destination shaping (module docstring); 0 when off, outside the lane or at the end."""
        w = self.config["destination_shaping"]
        if w == 0.0 or self.current_lane() != self.destination_lane or self._is_terminated():
            return 0.0
        distance = self.destination_x - self.vehicle.x
        return w * max(0.0, 1.0 - distance / self.config["destination_shaping_range"])

    def _advance(self) -> None:
        x = self.vehicle.x
        super()._advance()
        self.progress = float(self.vehicle.x - x)
        potential = self.destination_potential()
        self.shaping = self.config["shaping_gamma"] * potential - self._potential
        self._potential = potential

    def _outcome(self) -> tuple[bool, bool]:
        """``(passed, reached)``: whether the destination was passed, and in the right lane."""
        passed = self.vehicle.x >= self.destination_x
        return passed, passed and self.current_lane() == self.destination_lane

    def task_reward(self) -> float:
        passed, reached = self._outcome()
        if reached:
            return 200.0
        if passed or self.vehicle.crashed or self.off_road():
            return 0.0
        lane_reward = 1.0 if self.current_lane() == LEFT else 0.5
        distance = self.config["lane_reward_distance"]
        if distance > 0.0:
            return lane_reward * max(self.progress, 0.0) / distance
        return lane_reward / self.config["lane_reward_interval"]

    def centring_penalty(self) -> float:
        """The lateral part's lane-centring term (module docstring): ``-c * (offset / half lane width)^2``."""
        c = self.config["centring"]
        if c == 0.0:
            return 0.0
        offset = (self.vehicle.y - self.road.lane_center(self.current_lane())) / (0.5 * self.road.lane_width)
        return -c * offset * offset

    def _rewards(self, action) -> dict[str, float]:
        r = self.task_reward() + self.shaping
        return {"lateral": r + self.centring_penalty(), "longitudinal": r}

    def _reward(self, action) -> float:
        return self.task_reward()

    def _is_terminated(self) -> bool:
        passed, _ = self._outcome()
        return passed or self.vehicle.crashed or self.off_road()

    def _info(self, obs, action=None) -> dict:
        info = super()._info(obs, action)
        info["reached_destination"] = self._outcome()[1]
        return info
