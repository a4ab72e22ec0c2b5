"""The shared world of every scenario: road, traffic, ego car, indicators, rendering.

:class:`TwoLaneHighwayEnv` is a highway-env ``AbstractEnv``; the scenarios subclass it and
define which indicator subsets the two networks observe (``networks``), their rewards
(``_rewards``, named parts ``lateral`` and ``longitudinal``), ``_is_terminated`` and the
start state. One policy step is one 40 Hz simulation step.

Rendering (``render_mode="rgb_array"`` or ``"human"``) draws highway-env's view of the road with this
project's overlay: each lane's speed limits beside it, the destination's marker with its label, and one status
line (speed, distance to the destination and its lane; config ``status_line``, which the videos turn off
because their panel shows it). The view follows the ego car along the road and keeps the road centred
vertically, so that the road band and its labels stay in the frame. Config ``scaling`` is the zoom [px/m]:
by default 12, so the road's 7.5 m fill 90 of the view's 160 px and a car is 60 x 24 px, and the 1280 px
width shows about 27 m behind and 80 m ahead of the ego car. ``metadata["render_fps"]`` is the simulation
frequency: one rendered frame per 40 Hz step, so gymnasium's ``RecordVideo`` writes real-time files.
Headless (no ``DISPLAY`` or ``WAYLAND_DISPLAY``), :mod:`hrl_highway.envs` selects SDL's dummy video and
audio drivers before pygame is imported (no ``XDG_RUNTIME_DIR`` warnings), and offscreen drawing stays on.
"""

from __future__ import annotations

import math

import numpy as np
import pygame
from gymnasium import spaces
from highway_env.envs.common.abstract import AbstractEnv
from highway_env.envs.common.action import ActionType
from highway_env.envs.common.graphics import EnvViewer
from highway_env.envs.common.observation import ObservationType
from highway_env.vehicle.objects import Landmark

from hrl_highway.envs import validation as check
from hrl_highway.envs.ego import ACCELERATION_INCREMENTS, STEERING_INCREMENTS_DEG, EgoCar
from hrl_highway.envs.indicators import INDEX, NAMES, SUBSETS, IndicatorNoise, box, network_input, true_bounds
from hrl_highway.envs.policy_requests import StepRequests, drive
from hrl_highway.envs.road import KMH, LANE_NAMES, LEFT, RIGHT, TwoLaneHighway
from hrl_highway.envs.traffic import CAR_LENGTH, CAR_WIDTH, TRAFFIC_MODELS, TrafficFlow

N_STEERING, N_ACCELERATION = len(STEERING_INCREMENTS_DEG), len(ACCELERATION_INCREMENTS)
RAD2DEG = 180.0 / math.pi
#: colours of the overlay: labels, the destination's label (the marker's blue, lighter)
LABEL_COLOR, DESTINATION_COLOR = (255, 255, 255), (150, 190, 255)


def format_distance(metres: float, width: int = 0) -> str:
    """A distance in whole metres, without a negative zero: ``-0.4`` is ``"0 m"``, ``-1.6`` is ``"-2 m"``.

    :param metres: the distance [m]
    :param width: the number's minimum width (right-aligned), for labels that must not jump
    """
    return f"{round(metres):{width}d} m"


class HighwayViewer(EnvViewer):
    """highway-env's viewer, following the ego car along the road and keeping the road centred vertically (the
    road band and its labels stay in the frame, whichever lane the ego car is in), and drawing offscreen even
    under SDL's dummy video driver (highway-env's own viewer then draws nothing)."""

    def __init__(self, env: TwoLaneHighwayEnv, config: dict | None = None) -> None:
        super().__init__(env, config)
        self.enabled = self.enabled or self.offscreen

    def window_position(self) -> np.ndarray:
        return np.array([self.env.vehicle.x, self.env.road.line_y[1]])


class IncrementAction(ActionType):
    """``MultiDiscrete([9, 9])``: (steering-increment index, acceleration-increment index)."""

    def space(self) -> spaces.MultiDiscrete:
        return spaces.MultiDiscrete([N_STEERING, N_ACCELERATION])

    @property
    def vehicle_class(self) -> type:
        return EgoCar

    @staticmethod
    def indices(action) -> tuple[int, int]:
        """Validate an action and return its two indices; raise ``ValueError`` if it is invalid."""
        if type(action) is np.ndarray and action.shape == (2,) and action.dtype.kind in "iu":
            i, j = action.tolist()  # the policies' and learners' actions: Python ints at once
            if 0 <= i < N_STEERING and 0 <= j < N_ACCELERATION:
                return i, j
        try:
            first, second = action
            i, j = int(first), int(second)
        except (TypeError, ValueError):
            raise ValueError(
                f"action must be two integer indices (steering in 0..{N_STEERING - 1}, "
                f"acceleration in 0..{N_ACCELERATION - 1}), got {action!r}"
            ) from None
        if not (0 <= i < N_STEERING and 0 <= j < N_ACCELERATION) or i != first or j != second:
            raise ValueError(
                f"action {action!r} is outside MultiDiscrete([{N_STEERING}, {N_ACCELERATION}]): "
                f"steering index must be in 0..{N_STEERING - 1}, acceleration index in 0..{N_ACCELERATION - 1}"
            )
        return i, j

    def act(self, action) -> None:
        i, j = self.indices(action)
        self.controlled_vehicle.apply_increments(i, j)


class IndicatorObservation(ObservationType):
    """``Dict(lateral=Box, longitudinal=Box)``: the noisy indicator subsets of the two networks, as network
    inputs (:func:`~hrl_highway.envs.indicators.network_input`)."""

    def __init__(self, env: TwoLaneHighwayEnv, lateral: str, longitudinal: str) -> None:
        super().__init__(env)
        self.lateral_index = SUBSETS[lateral]
        self.longitudinal_index = SUBSETS[longitudinal]

    def space(self) -> spaces.Dict:
        low, high, m = self.env.bounds_low, self.env.bounds_high, self.env.config["noise_scale"]
        return spaces.Dict(
            {
                "lateral": box(self.lateral_index, low, high, m),
                "longitudinal": box(self.longitudinal_index, low, high, m),
            }
        )

    def observe(self) -> dict[str, np.ndarray]:
        noisy = self.env.noisy_indicators()
        return {
            "lateral": network_input(noisy, self.lateral_index),
            "longitudinal": network_input(noisy, self.longitudinal_index),
        }


class SingleIndicatorObservation(ObservationType):
    """``Box``: one indicator subset as the input of a single network that decides both increments (the flat
    baseline learned by one PPO network, :mod:`hrl_highway.envs.driving_task`'s ``observation: single``)."""

    def __init__(self, env: TwoLaneHighwayEnv, subset: str) -> None:
        super().__init__(env)
        self.index = SUBSETS[subset]

    def space(self) -> spaces.Box:
        return box(self.index, self.env.bounds_low, self.env.bounds_high, self.env.config["noise_scale"])

    def observe(self) -> np.ndarray:
        return network_input(self.env.noisy_indicators(), self.index)


class TwoLaneHighwayEnv(AbstractEnv):
    """Base class of the scenarios on the paper's two-lane highway.

    Scenario classes set ``networks = (lateral_subset, longitudinal_subset)`` (keys of
    :data:`hrl_highway.envs.indicators.SUBSETS`) and implement ``_rewards``, ``_is_terminated``
    and, where the start differs, ``_start_lane``.
    """

    #: the indicator subsets (keys of :data:`~hrl_highway.envs.indicators.SUBSETS`) the lateral and the longitudinal
    #: network observe; a property in the scenarios where they depend on the lane
    networks: tuple[str, str] = ("master", "master")
    #: lowest D_D [m] when the episode ends at the destination (None: it may be passed by the road's length)
    DESTINATION_PASSED_BOUND: float | None = None
    #: highway-env keys we keep, checked only loosely (rendering)
    _RENDER_KEYS = (
        "screen_width", "screen_height", "centering_position", "scaling", "show_trajectories",
        "render_agent", "offscreen_rendering", "manual_control", "real_time_rendering",
    )

    @classmethod
    def default_config(cls) -> dict:
        config = super().default_config()
        for key in ("observation", "action", "other_vehicles_type"):
            config.pop(key, None)
        config.update(
            {
                "simulation_frequency": 40,  # [Hz] the paper's system frequency
                "policy_frequency": 40,  # [Hz] one decision per simulation step
                "duration": 5000,  # [steps] t_max, then the episode is truncated
                "lane_width": 3.75,  # [m]
                "speed_limits": {"left": [100.0, 120.0], "right": [60.0, 100.0]},  # [km/h] [lower, upper]
                "traffic_density": 12.0,  # [cars/km/lane] busy but flowing (20 is about a lane's capacity)
                "traffic_model": "toledo",  # "toledo" | "idm" (highway-env's IDM)
                "traffic_update_interval": 0.1,  # [s] drivers revise their acceleration this often
                "traffic_window": [250.0, 250.0],  # [m] simulated traffic behind, ahead of the ego car
                "sensing_range": 200.0,  # [m] farther cars are reported as phantoms
                "noise_scale": 1.0,  # [-] M, multiplies the max noise of the state table
                "steering_limit": 10.0,  # [deg] bound of the front-wheel angle
                "acceleration_limits": [-6.0, 3.0],  # [m/s^2] bounds of the acceleration state
                "max_speed": 150.0,  # [km/h] top speed of the ego car
                # [1/s] k of the ego car's speed limiter (beyond the paper, docs/decisions.md#d31): its acceleration
                # is cut to at most max(0, k (v_upper - u)), v_upper the upper limit of the lane its centre is in;
                # 0: none (the paper)
                "speed_limiter": 0.0,
                # [m/s^2] the ego car's lateral-acceleration limiter (beyond the paper, docs/decisions.md#d41): its
                # front-wheel angle is held within the angle of steady cornering at this lateral acceleration and its
                # speed (at most steering_limit); the linear tyres otherwise give any lateral acceleration asked; 0: none
                # (the paper)
                "lateral_acceleration_limit": 0.0,
                "start_lane": "random",  # "left" | "right" | "random"
                "destination_lane": "random",  # "left" | "right" | "random" | "same" (as the start)
                "destination_distance": [500.0, 1000.0],  # [m] ahead of the start
                "road_length": 20_000.0,  # [m]
                "screen_width": 1280,  # [px]
                "screen_height": 160,  # [px] the road's 7.5 m at the default zoom are 90 px, with room for labels
                "scaling": 12.0,  # [px/m] the zoom of the view
                "centering_position": [0.25, 0.5],  # the ego car at a quarter of the width, the road's middle centred
                "status_line": True,  # speed and destination in the view (videos show them in their panel)
            }
        )
        return config

    @classmethod
    def config_rules(cls) -> dict[str, check.Rule]:
        """One validation rule per allowed config key (scenarios extend this)."""
        rules = {key: check.anything() for key in cls._RENDER_KEYS}
        rules.update(
            {
                "neighbour_vehicles_connected_lanes": check.boolean(),
                "simulation_frequency": check.integer(1),
                "policy_frequency": check.integer(1),
                "duration": check.integer(1),
                "lane_width": check.number(2.5, 5.0),
                "speed_limits": check.speed_limits(),
                "traffic_density": check.number(0.0, 60.0),
                "traffic_model": check.choice(*TRAFFIC_MODELS),
                "traffic_update_interval": check.number(0.0, 1.0, strict_minimum=True),
                "traffic_window": check.pair(50.0),
                "sensing_range": check.number(10.0, strict_minimum=True),
                "noise_scale": check.number(0.0),
                "steering_limit": check.number(0.0, 45.0, strict_minimum=True),
                "acceleration_limits": check.interval(strict=True),
                "max_speed": check.number(30.0, 300.0),
                "speed_limiter": check.number(0.0, 10.0),
                "lateral_acceleration_limit": check.number(0.0, 50.0),
                "start_lane": check.choice("left", "right", "random"),
                "destination_lane": check.choice("left", "right", "random", "same"),
                "destination_distance": check.interval(minimum=0.0),
                "road_length": check.number(1000.0),
                "screen_width": check.integer(16),
                "screen_height": check.integer(16),
                "scaling": check.number(0.0, 200.0, strict_minimum=True),
                "status_line": check.boolean(),
            }
        )
        return rules

    def configure(self, config: dict | None) -> None:
        merged = dict(self.config)
        if config:
            merged.update(config)
        check.validate(merged, self.config_rules(), type(self).__name__)
        if merged["policy_frequency"] != merged["simulation_frequency"]:
            raise ValueError(
                f"config key 'policy_frequency': got {merged['policy_frequency']!r}, allowed: "
                f"{merged['simulation_frequency']} (= simulation_frequency; the policies act at every simulation step)"
            )
        lo, hi = merged["acceleration_limits"]
        if not lo < 0.0 < hi:
            raise ValueError(f"config key 'acceleration_limits': got {[lo, hi]!r}, allowed: lower < 0 < upper")
        window = merged["traffic_window"]
        if merged["sensing_range"] > min(window):
            raise ValueError(
                f"config key 'sensing_range': got {merged['sensing_range']!r}, allowed: at most "
                f"min(traffic_window) = {min(window)} m, so that neighbours within range are simulated"
            )
        super().configure(config)
        self._derive_constants()
        self.update_metadata()

    def _derive_constants(self) -> None:
        c = self.config
        self.dt = 1.0 / c["simulation_frequency"]
        self.lane_limits_kmh = (tuple(c["speed_limits"]["left"]), tuple(c["speed_limits"]["right"]))
        self.speed_limiter_gain = float(c["speed_limiter"])
        self.lateral_acceleration_limit = float(c["lateral_acceleration_limit"])
        self.bounds_low, self.bounds_high = true_bounds(
            lane_width=c["lane_width"],
            sensing_range=c["sensing_range"],
            steering_limit_deg=c["steering_limit"],
            acceleration_limits=tuple(c["acceleration_limits"]),
            max_speed_kmh=c["max_speed"],
            max_destination=c["destination_distance"][1],
            road_length=c["road_length"],
        )
        self.bounds_low[INDEX["D_D"]] = self.DESTINATION_PASSED_BOUND or -c["road_length"]
        limit_values = [self.lane_limits_kmh[LEFT][1], self.lane_limits_kmh[LEFT][0],
                        self.lane_limits_kmh[RIGHT][1], self.lane_limits_kmh[RIGHT][0]]
        self.bounds_high[[INDEX["V_LU"], INDEX["V_LL"], INDEX["V_RU"], INDEX["V_RL"]]] = np.maximum(
            200.0, np.array(limit_values)
        )

    def define_spaces(self) -> None:
        self.observation_type = IndicatorObservation(self, *self.networks)
        self.action_type = IncrementAction(self)
        self.observation_space = self.observation_type.space()
        self.action_space = self.action_type.space()

    # ------------------------------------------------------------------ scene
    def _start_lane(self) -> int:
        choice = self.config["start_lane"]
        if choice == "random":
            return int(self.np_random.integers(2))
        return LANE_NAMES.index(choice)

    def _start_speed(self, lane: int) -> float:
        """Random start speed within the lane's limits [m/s]."""
        lo, hi = self.lane_limits_kmh[lane]
        return float(self.np_random.uniform(lo, hi)) * KMH

    def _traffic_density(self) -> float:
        """This episode's traffic density [cars/km/lane]: config ``traffic_density`` (scenarios may draw it)."""
        return float(self.config["traffic_density"])

    def _reset(self) -> None:
        c = self.config
        self.road = TwoLaneHighway(
            lane_width=c["lane_width"],
            speed_limits_kmh=self.lane_limits_kmh,
            length=c["road_length"],
            start=-c["traffic_window"][0] - 500.0,
            np_random=self.np_random,
        )
        lane = self._start_lane()
        speed = self._start_speed(lane)
        ego = EgoCar(
            self.road,
            [0.0, self.road.lane_center(lane)],
            speed=speed,
            steering_limit_deg=c["steering_limit"],
            acceleration_limits=tuple(c["acceleration_limits"]),
            max_speed=c["max_speed"] * KMH,
        )
        self.road.ego = ego
        self.vehicle = ego
        self.traffic = TrafficFlow(
            self.road,
            self.np_random,
            density=self._traffic_density(),
            window=tuple(c["traffic_window"]),
            sensing_range=c["sensing_range"],
            model=c["traffic_model"],
            update_interval=c["traffic_update_interval"],
            dt=self.dt,
        )
        v_fast = self.lane_limits_kmh[lane][1] * KMH
        v_slow = self.lane_limits_kmh[lane][0] * KMH
        clearance = (self.traffic.safe_gap(v_fast, speed), self.traffic.safe_gap(speed, v_slow))
        self.traffic.populate(0.0, lane, clearance)
        self.traffic.maintain(ego)
        self.start_lane = lane
        dest_choice = c["destination_lane"]
        if dest_choice == "random":
            self.destination_lane = int(self.np_random.integers(2))
        elif dest_choice == "same":
            self.destination_lane = lane
        else:
            self.destination_lane = LANE_NAMES.index(dest_choice)
        self.destination_x = float(self.np_random.uniform(*c["destination_distance"]))
        self.road.objects = [Landmark(self.road, [self.destination_x, self.road.lane_center(self.destination_lane)])]
        self.noise = IndicatorNoise(c["noise_scale"], self.np_random)
        self._indicator_step = -1
        self.collision_kind: str | None = None
        self._scan()

    # ------------------------------------------------------------------ dynamics
    #: whether a step may ask frozen policies for actions (:meth:`step_requests` yields): a batched vec env steps
    #: the envs that may together (:func:`hrl_highway.agents.vec_env.prepare_steps`) and the others as usual
    MAKES_REQUESTS: bool = False
    #: a step's result computed ahead with other envs' requests batched (:func:`hrl_highway.agents.vec_env.prepare_steps`),
    #: returned by the next ``step``
    prepared_step: tuple | None = None

    def step(self, action) -> tuple[dict[str, np.ndarray], float, bool, bool, dict]:
        """highway-env's ``AbstractEnv.step``, written as :meth:`step_requests` and driven here one request at a
        time (:func:`~hrl_highway.envs.policy_requests.drive`); or the result :func:`~hrl_highway.agents.vec_env.prepare_steps` computed for
        this action with the requests of other envs batched.

        :param action: ``[steering index, acceleration index]``
        :return: observation, reward, terminated, truncated, info
        """
        prepared, self.prepared_step = self.prepared_step, None
        if prepared is not None:
            return prepared
        return drive(self.step_requests(action))

    def step_requests(self, action) -> StepRequests:
        """One step (highway-env's ``AbstractEnv.step``) as a generator: it yields a
        :class:`~hrl_highway.envs.policy_requests.PolicyRequest` wherever a frozen policy drives inside the step
        (a lane change's hand-over), is sent that policy's action, and returns the step's result.

        :param action: ``[steering index, acceleration index]``
        """
        if self.road is None or self.vehicle is None:
            raise NotImplementedError("The road and vehicle must be initialized in the environment implementation")
        self.time += 1 / self.config["policy_frequency"]
        yield from self._simulation(action)
        obs = self.observation_type.observe()
        reward = self._reward(action)
        terminated = self._is_terminated()
        truncated = self._is_truncated()
        info = self._info(obs, action)
        if self.render_mode == "human":
            self.render()
        return obs, reward, terminated, truncated, info

    def _simulate(self, action=None) -> None:
        """Apply the action's increments and advance traffic and ego car by one 40 Hz step."""
        self.action_type.act(action)
        self._advance()

    def drive_step(self, action) -> tuple[bool, bool]:
        """One 40 Hz step driven from outside :meth:`step` (the options env drives its maneuvers' steps so):
        the clock, the action's increments and the world advance as in :meth:`step`, with no observation,
        reward or info.

        :param action: ``[steering index, acceleration index]``
        :return: ``(terminated, truncated)`` after the step
        """
        self.time += 1 / self.config["policy_frequency"]
        self._simulate(action)
        return self._is_terminated(), self._is_truncated()

    def step_info(self, action=None) -> dict:
        """The info :meth:`step` would return in the current state (for a caller that drove :meth:`drive_step`).

        :param action: the last action driven
        """
        return self._info(None, action)

    def _simulation(self, action) -> StepRequests:
        """:meth:`_simulate` as a generator of requests (scenarios whose step drives frozen policies override it)."""
        self._simulate(action)
        yield from ()

    def _advance(self) -> None:
        """One simulation step of the world with the ego car's current actuator states (after its speed limiter)."""
        if self.speed_limiter_gain > 0.0:
            self._limit_speed()
        if self.lateral_acceleration_limit > 0.0:
            self._limit_steering()
        self.traffic.step(self.dt, self.vehicle)
        self.vehicle.step(self.dt)
        self.steps += 1
        self._scan()

    def _limit_speed(self) -> None:
        """The ego car's speed limiter (config ``speed_limiter``, beyond the paper): like a car's speed limiter it cuts
        the drive and never brakes. The acceleration state is cut to ``max(0, k (v_upper - u))``, so that the car
        approaches its lane's upper limit and cannot pass it by accelerating (``k dt <= 1``), while it may coast
        above the limit (a start or a change into the slower lane) and brake as it will."""
        ego = self.vehicle
        upper = self.lane_limits_kmh[self.current_lane()][1] * KMH
        cap = self.speed_limiter_gain * (upper - ego.u)
        cap = cap if cap > 0.0 else 0.0
        if ego.acceleration > cap:
            ego.acceleration = cap

    #: [m/s] below this speed the lateral-acceleration limiter takes the angle of this speed (steady cornering asks
    #: for ever larger angles as the speed goes to 0; there the steering limit bounds it anyway)
    LIMITER_MIN_SPEED = 1.0

    def _limit_steering(self) -> None:
        """The ego car's lateral-acceleration limiter (config ``lateral_acceleration_limit``, beyond the paper): the
        front-wheel angle state is held within the angle at which the car would corner steadily with that lateral
        acceleration at its speed (:meth:`~hrl_highway.envs.ego.BicycleParameters.steady_state_steering`), so that
        no sequence of increments asks the linear tyres for more; the steering limit still bounds it."""
        ego = self.vehicle
        speed = ego.u if ego.u > self.LIMITER_MIN_SPEED else self.LIMITER_MIN_SPEED
        bound = ego.parameters.steady_state_steering(self.lateral_acceleration_limit, speed)
        if ego.steering > bound:
            ego.steering = bound
        elif ego.steering < -bound:
            ego.steering = -bound

    def _scan(self) -> None:
        """Find the ego car's neighbours and check for a collision with them."""
        ego, traffic = self.vehicle, self.traffic
        self._neighbours = (traffic.neighbours(LEFT, ego.x), traffic.neighbours(RIGHT, ego.x))
        crashed = False
        reach = ego.footprint_half_extents()[1] + 0.5 * CAR_WIDTH
        for lane, (front, back) in enumerate(self._neighbours):
            y = self.road.lane_center(lane)
            if abs(y - ego.y) >= reach:  # EgoCar.overlaps' first test, failed by both cars of the lane
                continue
            for k in (front, back):
                if k >= 0 and ego.overlaps(float(traffic.x[k]), y, CAR_LENGTH, CAR_WIDTH):
                    if not (crashed or ego.crashed):
                        self.collision_kind = self._collision_kind(lane, ahead=k == front)
                    crashed = True
        ego.crashed = ego.crashed or crashed

    def _collision_kind(self, lane: int, ahead: bool) -> str:
        """What the ego car's first collision was, with a car of ``lane`` ahead of or behind its centre:
        ``rear_end`` (it ran into the car ahead in its own lane), ``hit_from_behind`` (the car behind in its
        own lane ran into it) or ``side`` (a car of the other lane, which the ego car's body reached)."""
        if lane != self.current_lane():
            return "side"
        return "rear_end" if ahead else "hit_from_behind"

    def refresh(self) -> None:
        """Recompute neighbours, collision state and indicators after editing the scene by hand."""
        self._indicator_step = -1
        self._scan()

    # ------------------------------------------------------------------ indicators
    def indicator_values(self) -> np.ndarray:
        """The 26 noise-free indicators as an array in table order (cached per step)."""
        if self._indicator_step == self.steps:
            return self._indicators
        ego, traffic, road = self.vehicle, self.traffic, self.road
        y_left, y_mid, y_right = road.line_y
        lane = road.lane_of(ego.y)
        (lu_lo, lu_hi), (ru_lo, ru_hi) = self.lane_limits_kmh
        rng = traffic.sensing_range
        values = [
            ego.steering * RAD2DEG,
            ego.u * 3.6,
            ego.acceleration,
            (ego.psi + math.pi) % (2.0 * math.pi) * RAD2DEG - 180.0,
            ego.y - y_left,
            ego.y - y_mid,
            y_right - ego.y,
            float(lane),
            lu_hi, lu_lo, ru_hi, ru_lo,
        ]
        half = 0.5 * (ego.LENGTH + CAR_LENGTH)
        x, v, a = traffic.x, traffic.v, traffic.a
        ego_x = ego.x
        for lane_index, (front, back) in enumerate(self._neighbours):
            upper = self.lane_limits_kmh[lane_index][1]
            for k, sign in ((front, 1.0), (back, -1.0)):
                gap = sign * (x.item(k) - ego_x) - half if k >= 0 else rng  # Python floats: the same arithmetic
                if gap >= rng:
                    values += [rng, upper, 0.0]
                else:
                    values += [gap, v.item(k) * 3.6, a.item(k)]
        values += [float(self.destination_lane), self.destination_x - ego.x]
        self._indicators = np.minimum(np.maximum(np.array(values), self.bounds_low), self.bounds_high)
        self._indicator_step = self.steps
        return self._indicators

    def noisy_indicators(self) -> np.ndarray:
        """The 26 indicators as observed, with sensing noise."""
        return self.noise(self.indicator_values())

    def indicators(self) -> dict[str, float]:
        """The 26 noise-free indicators keyed by the names of the state table, in its units."""
        return dict(zip(NAMES, self.indicator_values().tolist(), strict=True))

    # ------------------------------------------------------------------ outcome
    def current_lane(self) -> int:
        """Lane containing the ego car's centre (0 = left, 1 = right)."""
        return self.road.lane_of(self.vehicle.y)

    def off_road(self) -> bool:
        """Whether the ego car's centre has crossed an edge line of the road."""
        y_left, _, y_right = self.road.line_y
        return not (y_left <= self.vehicle.y <= y_right)

    def crossed_lane_lines(self, lane: int) -> bool:
        """Whether the ego car's centre is outside the lines of ``lane``."""
        lines = self.road.line_y
        return not (lines[lane] <= self.vehicle.y <= lines[lane + 1])

    def longitudinal_speed_reward(self, lane: int, lookahead: float = 0.0) -> float:
        """The driving-in-lane longitudinal reward of SPEC section 4 for the current speed, or (beyond the paper)
        for the speed the car reaches after ``lookahead`` seconds at its acceleration when that acceleration is
        positive: accelerating towards the upper limit then costs as soon as it would pass it.

        :param lane: the lane whose limits apply
        :param lookahead: [s] 0 for the paper's reward
        """
        speed = (self.vehicle.u + lookahead * max(self.vehicle.acceleration, 0.0)) * 3.6
        lower, upper = self.lane_limits_kmh[lane]
        if lower <= speed <= upper:
            return 2.0 - 0.01 * (upper - speed)
        if -20.0 <= upper - speed <= 0.0:
            return 0.5 + 0.01 * (upper - speed)
        if -40.0 <= speed - lower <= 0.0:
            return 0.5 + 0.01 * (speed - lower)
        return 0.0

    def _reward(self, action) -> float:
        return float(sum(self._rewards(action).values()))

    def _is_truncated(self) -> bool:
        return self.steps >= self.config["duration"]

    def _info(self, obs, action=None) -> dict:
        info = super()._info(obs, action)
        info["lane_departure"] = self.lane_departure()
        info["lane"] = self.current_lane()
        info["collision_kind"] = self.collision_kind  # None unless crashed (see _collision_kind)
        return info

    def lane_departure(self) -> bool:
        """Whether the ego car left where it may drive (scenarios define it)."""
        return self.off_road()

    # ------------------------------------------------------------------ rendering
    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 40}

    def update_metadata(self, video_real_time_ratio: int = 1) -> None:
        """``metadata["render_fps"]``: the simulation frequency times ``video_real_time_ratio``, in this env's own
        copy of ``metadata``. Every rendered frame is one simulation step (the policies act at every step), so 1
        plays in real time; highway-env's own default of 2 played videos at twice the speed."""
        self.metadata = {**self.metadata,
                         "render_fps": video_real_time_ratio * self.config["simulation_frequency"]}

    def render(self) -> np.ndarray | None:
        """Render with highway-env's viewer (:class:`HighwayViewer`) plus the overlay of :meth:`_draw_overlay`."""
        if self.render_mode is None:
            return super().render()
        self.vehicle._sync()
        if self.viewer is None:
            self.viewer = HighwayViewer(self)
        self.enable_auto_render = True
        self.viewer.display()
        self._draw_overlay(self.viewer.sim_surface)
        if not self.viewer.offscreen:
            self.viewer.screen.blit(self.viewer.sim_surface, (0, 0))
            pygame.display.flip()
            self.viewer.handle_events()
        if self.render_mode == "rgb_array":
            return self.viewer.get_image()
        return None

    def status_text(self) -> str:
        """The status line: speed, distance to the destination and its lane."""
        return (f"V {self.vehicle.u * 3.6:5.1f} km/h   destination "
                f"{format_distance(self.destination_x - self.vehicle.x)} ({LANE_NAMES[self.destination_lane]} lane)")

    def _draw_overlay(self, surface) -> None:
        """Speed limits beside each lane, the destination's label beside its marker when it is in view, the status
        line. The texts drawn are kept in ``overlay_texts`` (for tests and tools)."""
        if not pygame.font.get_init():
            pygame.font.init()
        font = pygame.font.Font(None, 20)
        self.overlay_texts: list[str] = []

        def draw(text: str, position: tuple[int, int], color=LABEL_COLOR, align: str = "left",
                 above: bool = False) -> None:
            image = font.render(text, True, color)
            x, y = position
            surface.blit(image, (x - image.get_width() if align == "right" else x, y - image.get_height() if above else y))
            self.overlay_texts.append(text)

        y_left, _, y_right = self.road.line_y
        lines = {LEFT: (y_left, True), RIGHT: (y_right, False)}  # the lane's outer line, label above or below it
        for lane, (y_line, above) in lines.items():
            lower, upper = self.lane_limits_kmh[lane]
            _, y_pix = surface.pos2pix(self.vehicle.x, y_line)
            draw(f"{LANE_NAMES[lane]} lane {lower:g}-{upper:g} km/h", (5, y_pix - 3 if above else y_pix + 3),
                 above=above)
        for marker in self.road.objects:  # the destination's Landmark (highway-env draws it in blue)
            x_pix, y_pix = surface.pos2pix(marker.position[0] + marker.LENGTH / 2, marker.position[1])
            if 0 <= x_pix < surface.get_width():
                draw("destination", (x_pix + 4, y_pix - font.get_height() // 2), DESTINATION_COLOR)
        if self.config["status_line"]:
            _, y_pix = surface.pos2pix(self.vehicle.x, y_right)
            draw(self.status_text(), (surface.get_width() - 5, y_pix + 3), align="right")
