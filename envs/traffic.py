r"""Continuous surrounding traffic on the two-lane highway, simulated as arrays.

Traffic never changes lanes, so the order of the cars inside a lane never changes while the
flow is collision-free. The flow keeps every car in flat numpy arrays sorted by ``(lane, x)``;
the leader of car ``i`` is car ``i + 1`` unless ``i`` is the first car of its lane. One step of
all cars is a handful of vectorised numpy operations, no Python loop over cars or pairs of cars.
highway-env ``Vehicle`` objects mirror the arrays only when someone reads ``road.vehicles``
(the renderer, for instance).

Car-following model (default ``"toledo"``)
------------------------------------------
The acceleration model of the MITSIMLab family used by Toledo (2007, *Integrated driving
behavior modeling*, Transportation Research Part C 15(2)) — Yang & Koutsopoulos (1996), Ahmed
(1999) — with three regimes chosen by the time headway :math:`h = g / V` to the leader
(:math:`g` bumper-to-bumper gap [m], :math:`V` own speed [m/s], :math:`\Delta V = V_{lead} - V`):

- free flow, :math:`h > h_{upper}`: :math:`a = \lambda (V_{des} - V)`, clipped to
  :math:`[-b_{comfort}, a_{max}]` — accelerate towards the desired speed, or decelerate
  normally when above it;
- car following, :math:`h_{lower} \le h \le h_{upper}`: the Gazis-Herman-Rothery stimulus-response
  law :math:`a = \alpha^\pm V^{\beta^\pm} g^{-\gamma^\pm} \Delta V`, with separate parameters for
  accelerating (:math:`\Delta V \ge 0`, superscript +) and decelerating (:math:`\Delta V < 0`, -),
  never above the free-flow acceleration;
- emergency, :math:`h < h_{lower}`, or closing in so fast that matching the leader's speed needs
  more than the comfortable deceleration (:math:`b_{req} = \tfrac{1}{2}\Delta V^2 / (g - s_0) >
  b_{comfort}`, our addition: a headway rule alone lets a car approach a stopped one in free flow
  until it is too late): :math:`a = \min(a_{cf}^-, a_{lead} - b_{req})` when closing in (the
  deceleration that matches the leader's speed within the current gap, as in Yang &
  Koutsopoulos), a gentle :math:`-b_{open}` to reopen the gap otherwise.

All accelerations are clipped to :math:`[-b_{max}, a_{max}]`.

Parameter values (SI units, :data:`TOLEDO_PARAMETERS`). Published estimates of this family vary
widely between data sets and unit systems (feet or metres, speeds in ft/s or mph), so the values
below are our own choice, not a copied estimate: the headway thresholds 0.5 s and 1.36 s are
MITSIM's defaults (Yang & Koutsopoulos 1996); the GHR exponents keep the classic signs
(acceleration grows with the gap, deceleration grows with speed and shrinks with the gap) and
the sensitivities are set so that a 2 m/s speed difference at a 40 m gap and 30 m/s gives about
0.5 m/s^2 of acceleration, and a 5 m/s closing speed at 20 m about 1.5 m/s^2 of braking. The
test suite drives 10 simulated minutes of dense traffic and finds no collision among traffic.

highway-env's IDM (``"idm"``)
-----------------------------
:math:`a = a_{max}[1 - (V/V_{des})^\delta - (s^*/g)^2]`,
:math:`s^* = d_0 + V T - V \Delta V / (2\sqrt{a_{max} b})`, with highway-env's ``IDMVehicle``
constants (``COMFORT_ACC_MAX``, ``-COMFORT_ACC_MIN``, ``TIME_WANTED``, ``DELTA``, and
``DISTANCE_WANTED`` less one car length, since our gap is bumper to bumper).

Continuous traffic
------------------
Cars live in a window of ``window = (behind, ahead)`` metres around the ego car. Each lane holds
``round(density * (behind + ahead) / 1000)`` cars: a car that leaves the window at one end is
removed once it is ``SPAWN_MARGIN`` beyond the window, and while a lane has fewer cars inside the
window than it should, new ones enter out of the ego car's sensing range on the side they come
from (behind if their desired speed is above the ego car's speed, ahead otherwise), at a spot
whose gaps to both neighbours are at least the safe gap :meth:`TrafficFlow.safe_gap`, no
faster than their leader. Should a lane have no car within 85 % of
``sensing_range`` ahead of or behind the ego car, one is spawned at 50-85 % of it (where the
gaps to its neighbours are safe) so that the ego car always has neighbours within range.
Desired speeds are uniform within the lane's limits.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from highway_env.vehicle.behavior import IDMVehicle
from highway_env.vehicle.kinematics import Vehicle

from hrl_highway.envs.road import KMH, TwoLaneHighway

CAR_LENGTH = Vehicle.LENGTH  # [m] highway-env's car length, for every car of the project
CAR_WIDTH = Vehicle.WIDTH  # [m]
FREE_GAP = 1.0e4  # [m] gap reported for a car without a leader
MIN_SPAWN_GAP = 10.0  # [m] smallest bumper-to-bumper spacing of cars placed at reset


@dataclass(frozen=True)
class ToledoParameters:
    """Parameters of the three-regime car-following model (SI units)."""

    h_lower: float = 0.5  # [s] emergency below this time headway
    h_upper: float = 1.36  # [s] free flow above this time headway
    free_flow_sensitivity: float = 0.4  # [1/s] lambda of the free-flow regime
    alpha_acc: float = 0.6  # GHR sensitivity when accelerating
    beta_acc: float = 0.0  # speed exponent when accelerating
    gamma_acc: float = 0.25  # gap exponent when accelerating
    alpha_dec: float = 2.0  # GHR sensitivity when decelerating
    beta_dec: float = 0.3  # speed exponent when decelerating
    gamma_dec: float = 0.9  # gap exponent when decelerating
    reopen_deceleration: float = 0.5  # [m/s^2] b_open, emergency regime while not closing in
    standstill_margin: float = 2.0  # [m] gap kept when the kinematic deceleration stops a car
    comfort_deceleration: float = 2.0  # [m/s^2] b_comfort
    max_acceleration: float = 2.5  # [m/s^2] a_max
    max_deceleration: float = 8.0  # [m/s^2] b_max


TOLEDO_PARAMETERS = ToledoParameters()
IDM_PARAMETERS = {
    "a_max": IDMVehicle.COMFORT_ACC_MAX,  # [m/s^2]
    "b": -IDMVehicle.COMFORT_ACC_MIN,  # [m/s^2]
    "time_wanted": IDMVehicle.TIME_WANTED,  # [s]
    "distance_wanted": IDMVehicle.DISTANCE_WANTED - CAR_LENGTH,  # [m] bumper to bumper
    "delta": IDMVehicle.DELTA,
}
TRAFFIC_MODELS = ("toledo", "idm")


def toledo_acceleration(
    v: np.ndarray, v_des: np.ndarray, gap: np.ndarray, dv: np.ndarray, a_lead: np.ndarray,
    p: ToledoParameters = TOLEDO_PARAMETERS,
) -> np.ndarray:
    """Acceleration of every car under the three-regime model (see module docstring).

    :param v: own speeds [m/s]
    :param v_des: desired speeds [m/s]
    :param gap: bumper-to-bumper gaps to the leaders [m] (``FREE_GAP`` without leader)
    :param dv: leader speed minus own speed [m/s]
    :param a_lead: leader accelerations [m/s^2]
    :param p: model parameters
    :return: accelerations [m/s^2]
    """
    g = np.maximum(gap, 0.1)
    vv = np.maximum(v, 0.1)
    headway = g / vv
    a_free = np.minimum(np.maximum(p.free_flow_sensitivity * (v_des - v), -p.comfort_deceleration), p.max_acceleration)
    closing = dv < 0.0
    a_cf = np.where(
        closing,
        p.alpha_dec * vv**p.beta_dec / g**p.gamma_dec * dv,
        p.alpha_acc * vv**p.beta_acc / g**p.gamma_acc * dv,
    )
    a_cf = np.minimum(a_cf, a_free)
    # kinematic deceleration that matches the leader's speed before the standstill margin
    b_required = np.where(closing, 0.5 * dv * dv / np.maximum(gap - p.standstill_margin, 0.1), 0.0)
    emergency = (headway < p.h_lower) | (b_required > p.comfort_deceleration)
    a_emergency = np.where(
        closing, np.minimum(np.minimum(a_cf, a_lead - b_required), a_free),
        np.minimum(a_free, -p.reopen_deceleration),
    )
    a = np.where(emergency, a_emergency, np.where(headway > p.h_upper, a_free, a_cf))
    return np.minimum(np.maximum(a, -p.max_deceleration), p.max_acceleration)


def idm_acceleration(
    v: np.ndarray, v_des: np.ndarray, gap: np.ndarray, dv: np.ndarray, a_lead: np.ndarray,
    p: dict = IDM_PARAMETERS,
) -> np.ndarray:
    """Acceleration of every car under highway-env's IDM (see module docstring).

    Same parameters and units as :func:`toledo_acceleration`; ``a_lead`` is unused.
    """
    a_max, b = p["a_max"], p["b"]
    s_star = p["distance_wanted"] + np.maximum(v * p["time_wanted"] - v * dv / (2.0 * np.sqrt(a_max * b)), 0.0)
    a = a_max * (1.0 - (np.maximum(v, 0.0) / v_des) ** p["delta"] - (s_star / np.maximum(gap, 0.1)) ** 2)
    return np.minimum(np.maximum(a, -TOLEDO_PARAMETERS.max_deceleration), a_max)


def _inserted(values: np.ndarray, position: int, value: float) -> np.ndarray:
    """``np.insert(values, position, value)`` for a 1-D array and one value, without its generality's overhead."""
    out = np.empty(len(values) + 1, dtype=values.dtype)
    out[:position] = values[:position]
    out[position] = value
    out[position + 1:] = values[position:]
    return out


class TrafficFlow:
    """All the cars around the ego car, as arrays sorted by ``(lane, x)``.

    :param road: the road the cars drive on (its lanes' speed limits bound desired speeds)
    :param np_random: the env's random generator, the only source of randomness
    :param density: cars per km per lane
    :param window: ``(behind, ahead)`` extent of the simulated window around the ego car [m]
    :param sensing_range: distance within which the ego car must always have neighbours [m]
    :param model: ``"toledo"`` or ``"idm"``
    :param update_interval: time between two revisions of the drivers' accelerations [s]
    :param dt: simulation time step [s]
    """

    SPAWN_MARGIN = 100.0  # [m] cars are removed this far outside the window; new ones enter within it
    SPAWN_TRIES = 4  # candidate spots tried when a neighbour must be spawned within sensing range

    def __init__(
        self,
        road: TwoLaneHighway,
        np_random: np.random.Generator,
        density: float = 12.0,
        window: tuple[float, float] = (250.0, 250.0),
        sensing_range: float = 200.0,
        model: str = "toledo",
        update_interval: float = 0.1,
        dt: float = 1.0 / 40.0,
    ) -> None:
        if model not in TRAFFIC_MODELS:
            raise ValueError(f"traffic model must be one of {TRAFFIC_MODELS}, got {model!r}")
        self.road = road
        self.np_random = np_random
        self.density = float(density)
        self.window = (float(window[0]), float(window[1]))
        self.sensing_range = float(sensing_range)
        self.acceleration_model = toledo_acceleration if model == "toledo" else idm_acceleration
        self.cars_per_lane = int(round(self.density * (self.window[0] + self.window[1]) / 1000.0))
        limits = np.array(road.speed_limits_kmh) * KMH  # [[lo, hi], [lo, hi]] in m/s
        self.lane_limits = limits
        self.lane_y = np.array([road.lane_center(0), road.lane_center(1)])
        self.length = CAR_LENGTH
        self._update_every = max(1, int(round(update_interval / dt)))
        self._tick = 0
        self._empty()
        self._mirrors: dict[int, Vehicle] = {}
        road.traffic = self

    # ------------------------------------------------------------------ state
    def _empty(self) -> None:
        self.x = np.zeros(0)  # [m] centre positions
        self.v = np.zeros(0)  # [m/s]
        self.a = np.zeros(0)  # [m/s^2]
        self.v_des = np.zeros(0)  # [m/s]
        self.lane = np.zeros(0, dtype=np.int64)
        self.ids = np.zeros(0, dtype=np.int64)
        self._next_id = 0
        self._reindex()

    def _reindex(self) -> None:
        """Recompute lane boundaries and the leader mask after cars were added or removed."""
        n = len(self.x)
        self.lane_start = np.array([0, int(np.searchsorted(self.lane, 1)), n])
        self._lane_slices = (slice(0, int(self.lane_start[1])), slice(int(self.lane_start[1]), n))
        has_leader = np.zeros(n, dtype=bool)
        if n > 1:
            has_leader[:-1] = self.lane[1:] == self.lane[:-1]
        self.has_leader = has_leader
        self.no_leader = ~has_leader

    def lane_slice(self, lane: int) -> slice:
        """Index range of the cars of ``lane`` in the arrays."""
        return self._lane_slices[lane]

    def safe_gap(self, v_follower: float, v_leader: float) -> float:
        """Smallest bumper-to-bumper gap at which a car may be placed [m].

        5 m plus 1.2 s of headway, plus the distance the follower needs to shed any speed
        excess over the leader at 3 m/s^2.
        """
        excess = max(v_follower - v_leader, 0.0)
        return 5.0 + 1.2 * v_follower + excess * excess / 6.0

    def _desired_speed(self, lane: int) -> float:
        lo, hi = self.lane_limits[lane]
        return float(self.np_random.uniform(lo, hi))

    def _insert(self, lane: int, x: float, v: float, v_des: float) -> None:
        sl = self.lane_slice(lane)
        pos = sl.start + int(np.searchsorted(self.x[sl], x))
        self.x = _inserted(self.x, pos, x)
        self.v = _inserted(self.v, pos, v)
        self.a = _inserted(self.a, pos, 0.0)
        self.v_des = _inserted(self.v_des, pos, v_des)
        self.lane = _inserted(self.lane, pos, lane)
        self.ids = _inserted(self.ids, pos, self._next_id)
        self._next_id += 1
        self._reindex()

    def _remove(self, mask: np.ndarray) -> None:
        keep = ~mask
        self.x, self.v, self.a = self.x[keep], self.v[keep], self.a[keep]
        self.v_des, self.lane, self.ids = self.v_des[keep], self.lane[keep], self.ids[keep]
        self._reindex()

    # ------------------------------------------------------------------ reset
    def populate(self, x_ego: float, ego_lane: int, ego_clearance: tuple[float, float]) -> None:
        """Fill the window around ``x_ego`` with traffic at the configured density.

        Cars are placed from the back of the window forwards with random spacings (at least
        ``MIN_SPAWN_GAP`` plus an exponential part whose mean gives the density); in the ego
        car's lane the stretch ``ego_clearance`` around the ego car is skipped. Each car drives
        at its desired speed unless that would close in on its leader from an unsafe gap, in
        which case it starts at its leader's speed.

        :param x_ego: longitudinal position of the ego car [m]
        :param ego_lane: the ego car's lane
        :param ego_clearance: ``(behind, ahead)`` bumper-to-bumper space kept free around the ego car [m]
        """
        self._empty()
        lo, hi = x_ego - self.window[0], x_ego + self.window[1]
        spacing = (hi - lo) / max(self.cars_per_lane, 1)
        extra = max(spacing - CAR_LENGTH - MIN_SPAWN_GAP, 1.0)
        for lane in (0, 1):
            xs: list[float] = []
            x = lo + float(self.np_random.uniform(0.0, spacing))
            while len(xs) < self.cars_per_lane and x <= hi:
                if lane == ego_lane and x_ego - ego_clearance[0] - CAR_LENGTH < x < x_ego + ego_clearance[1] + CAR_LENGTH:
                    x = x_ego + ego_clearance[1] + CAR_LENGTH
                    continue
                xs.append(x)
                x += CAR_LENGTH + MIN_SPAWN_GAP + float(self.np_random.exponential(extra))
            v_des = [self._desired_speed(lane) for _ in xs]
            speeds = list(v_des)
            for i in range(len(xs) - 2, -1, -1):  # from the front car backwards
                gap = xs[i + 1] - xs[i] - CAR_LENGTH
                if speeds[i] > speeds[i + 1] and gap < self.safe_gap(speeds[i], speeds[i + 1]):
                    speeds[i] = speeds[i + 1]
            k = len(self.x)
            self.x = np.concatenate([self.x, xs])
            self.v = np.concatenate([self.v, speeds])
            self.a = np.concatenate([self.a, np.zeros(len(xs))])
            self.v_des = np.concatenate([self.v_des, v_des])
            self.lane = np.concatenate([self.lane, np.full(len(xs), lane, dtype=np.int64)])
            self.ids = np.concatenate([self.ids, np.arange(k, k + len(xs), dtype=np.int64)])
            self._next_id = k + len(xs)
        self._reindex()

    def set_cars(self, lanes, xs, speeds, accelerations=None, desired_speeds=None) -> None:
        """Replace the traffic by the given cars (hand-built scenes, tests).

        :param lanes: lane of each car (0 = left, 1 = right)
        :param xs: centre positions [m]
        :param speeds: speeds [m/s]
        :param accelerations: accelerations [m/s^2] (default 0)
        :param desired_speeds: desired speeds [m/s] (default: the speeds)
        """
        lanes = np.asarray(lanes, dtype=np.int64)
        n = len(lanes)
        xs, speeds = np.asarray(xs, dtype=float), np.asarray(speeds, dtype=float)
        acc = np.zeros(n) if accelerations is None else np.asarray(accelerations, dtype=float)
        v_des = speeds.copy() if desired_speeds is None else np.asarray(desired_speeds, dtype=float)
        order = np.lexsort((xs, lanes))
        self.lane, self.x, self.v, self.a, self.v_des = lanes[order], xs[order], speeds[order], acc[order], v_des[order]
        self.ids = np.arange(n, dtype=np.int64)
        self._next_id = n
        self._reindex()

    # ------------------------------------------------------------------ dynamics
    def step(self, dt: float, ego) -> None:
        """Advance every car by ``dt`` seconds; followers of the ego car react to it.

        Drivers revise their acceleration every ``update_interval`` seconds (MITSIM-style
        update interval, so reaction times are between 0 and that interval); the window is
        maintained at the same moments. Positions and speeds integrate at every step.

        :param dt: time step [s]
        :param ego: the ego car (``x``, ``y``, ``speed``, ``acceleration``, ``LENGTH``, ``WIDTH``)
        """
        if self._tick % self._update_every == 0:
            self._update_accelerations(ego)
            self.maintain(ego)
        self._tick += 1
        v = self.v
        v_new = np.maximum(v + self.a * dt, 0.0)
        self.x = self.x + 0.5 * dt * (v + v_new)
        self.v = v_new

    def _update_accelerations(self, ego) -> None:
        x, v = self.x, self.v
        n = len(x)
        if not n:
            return
        gap = np.full(n, FREE_GAP)
        dv = np.zeros(n)
        a_lead = np.zeros(n)
        gap[:-1] = x[1:] - x[:-1] - CAR_LENGTH
        dv[:-1] = v[1:] - v[:-1]
        a_lead[:-1] = self.a[1:]
        no_leader = self.no_leader
        gap[no_leader] = FREE_GAP
        dv[no_leader] = 0.0
        a_lead[no_leader] = 0.0
        self._ego_as_leader(ego, gap, dv, a_lead)
        self.a = self.acceleration_model(v, self.v_des, gap, dv, a_lead)

    def _ego_as_leader(self, ego, gap: np.ndarray, dv: np.ndarray, a_lead: np.ndarray) -> None:
        """Make the closest car behind the ego car follow it in every lane the ego car touches."""
        reach = 0.5 * (self.road.lane_width + ego.WIDTH)
        rear = ego.x - 0.5 * ego.LENGTH
        for lane in (0, 1):
            if abs(ego.y - self.lane_y[lane]) >= reach:
                continue
            sl = self.lane_slice(lane)
            k = sl.start + int(np.searchsorted(self.x[sl], ego.x)) - 1  # last car behind the ego centre
            if k < sl.start:
                continue
            g = max(rear - self.x[k] - 0.5 * CAR_LENGTH, 0.01)
            if g < gap[k]:
                gap[k] = g
                dv[k] = ego.speed - self.v[k]
                a_lead[k] = ego.acceleration

    def maintain(self, ego) -> None:
        """Remove cars that left the window and spawn new ones to keep the density steady."""
        lo, hi = ego.x - self.window[0], ego.x + self.window[1]
        margin = self.SPAWN_MARGIN
        low, high = lo - margin, hi + margin
        if len(self.x) and (self.x.min() < low or self.x.max() > high):
            self._remove((self.x < low) | (self.x > high))
        for lane in (0, 1):
            sl = self.lane_slice(lane)
            xs = self.x[sl]
            deficit = self.cars_per_lane - int(np.count_nonzero((xs >= lo) & (xs <= hi)))
            for _ in range(deficit):
                # a new car enters where it comes from: behind if it is faster than the ego car
                v_des = self._desired_speed(lane)
                from_behind = v_des > ego.speed
                if not (self._spawn_at_edge(lane, v_des, from_behind, ego)
                        or self._spawn_at_edge(lane, v_des, not from_behind, ego)):
                    break
            self._keep_neighbours(lane, ego)

    def _spawn_at_edge(self, lane: int, v_des: float, behind: bool, ego) -> bool:
        """Spawn a car out of the ego car's sensing range, behind or ahead, where the gaps to
        its neighbours are safe (a few random spots are tried); True if spawned."""
        lo = self.sensing_range + 10.0
        hi = (self.window[0] if behind else self.window[1]) + self.SPAWN_MARGIN
        sign = -1.0 if behind else 1.0
        return self._spawn_at_first_safe_spot(lane, ego.x + sign * self.np_random.uniform(lo, hi, self.SPAWN_TRIES),
                                              v_des)

    def _spawn_at_first_safe_spot(self, lane: int, xs: np.ndarray, v_des: float) -> bool:
        """Insert a car (no faster than its future leader) at the first of the candidate spots ``xs`` where it keeps
        gaps of at least :meth:`safe_gap` to its future leader and follower; True if it was inserted. The candidates
        are checked one after the other, each with :meth:`safe_gap`'s arithmetic, in Python floats (a few candidates:
        cheaper than numpy calls on arrays of that size, and the same numbers)."""
        sl = self._lane_slices[lane]
        lane_x, lane_v = self.x[sl], self.v[sl]
        n = len(lane_x)
        for x, k in zip(xs.tolist(), lane_x.searchsorted(xs).tolist(), strict=True):
            v = v_des
            if k < n:  # the future leader
                front_v = lane_v.item(k)
                v = min(v_des, front_v)
                excess = max(v - front_v, 0.0)
                if lane_x.item(k) - x - CAR_LENGTH < 5.0 + 1.2 * v + excess * excess / 6.0:
                    continue
            if k > 0:  # the future follower
                back_v = lane_v.item(k - 1)
                excess = max(back_v - v, 0.0)
                if x - lane_x.item(k - 1) - CAR_LENGTH < 5.0 + 1.2 * back_v + excess * excess / 6.0:
                    continue
            self._insert(lane, x, v, v_des)
            return True
        return False

    def _keep_neighbours(self, lane: int, ego) -> None:
        """Spawn a car within the sensing range if the ego car's nearest neighbour ahead or
        behind in ``lane`` (not counting a car alongside) is beyond 85 % of it, so that one is
        always within range."""
        # look past a car alongside the ego car: it is about to become the car behind (or ahead)
        front, _ = self.neighbours(lane, ego.x + CAR_LENGTH)
        _, back = self.neighbours(lane, ego.x - CAR_LENGTH)
        reach = self.sensing_range
        for sign, j in ((1.0, front), (-1.0, back)):
            if j >= 0 and abs(self.x[j] - ego.x) < 0.85 * reach:
                continue
            v_des = self._desired_speed(lane)
            self._spawn_at_first_safe_spot(lane, ego.x + sign * (reach * self.np_random.uniform(0.5, 0.85, self.SPAWN_TRIES)),
                                           v_des)

    # ------------------------------------------------------------------ queries
    def neighbours(self, lane: int, x: float) -> tuple[int, int]:
        """Indices of the nearest car ahead of and behind position ``x`` in ``lane`` (-1 if none)."""
        sl = self._lane_slices[lane]
        k = sl.start + int(self.x[sl].searchsorted(x))
        front = k if k < sl.stop else -1
        back = k - 1 if k - 1 >= sl.start else -1
        return front, back

    def vehicles(self) -> list[Vehicle]:
        """highway-env vehicles mirroring the arrays (created and refreshed on demand)."""
        mirrors = {}
        out = []
        for i, car_id in enumerate(self.ids.tolist()):
            vehicle = self._mirrors.get(car_id)
            lane = int(self.lane[i])
            if vehicle is None:
                vehicle = Vehicle(self.road, [float(self.x[i]), float(self.lane_y[lane])], 0.0, float(self.v[i]))
            vehicle.position[0] = float(self.x[i])
            vehicle.position[1] = float(self.lane_y[lane])
            vehicle.speed = float(self.v[i])
            vehicle.action = {"steering": 0.0, "acceleration": float(self.a[i])}
            mirrors[car_id] = vehicle
            out.append(vehicle)
        self._mirrors = mirrors
        return out

    def count(self, lane: int, lo: float, hi: float) -> int:
        """Number of cars of ``lane`` whose centre lies in ``[lo, hi]``."""
        xs = self.x[self.lane_slice(lane)]
        return int(np.count_nonzero((xs >= lo) & (xs <= hi)))

    def min_gap(self) -> float:
        """Smallest bumper-to-bumper gap between consecutive cars of a lane [m] (inf if none)."""
        if len(self.x) < 2:
            return float("inf")
        gaps = self.x[1:] - self.x[:-1] - CAR_LENGTH
        gaps = gaps[self.has_leader[:-1]]
        return float(gaps.min()) if len(gaps) else float("inf")
