r"""The ego car: a dynamic bicycle model driven by steering and acceleration increments.

State: position :math:`(x, y)` [m], heading :math:`\psi` [rad] (0 along the road, positive
towards the right-hand side, i.e. towards +y), longitudinal and lateral speeds :math:`u, v`
[m/s] in the car frame, yaw rate :math:`\omega` [rad/s], front-wheel angle :math:`\delta` [rad]
and longitudinal acceleration :math:`a` [m/s^2]. The last two are states because the policies
act through increments (SPEC section 2).

Dynamics: the 3-DOF single-track model with linear tyres of the GOPS project (parameters
below), discretised with the semi-implicit scheme of Ge et al. (2021, "Numerically stable
dynamic bicycle model for discrete-time control"): the lateral speed and the yaw rate are
taken implicitly, which keeps the update stable at any speed including standstill (the
denominators :math:`m u - \Delta t (k_f + k_r)` and :math:`I_z u - \Delta t (l_f^2 k_f + l_r^2
k_r)` never vanish because the cornering stiffnesses are negative):

.. math::

    x' &= x + \Delta t (u \cos\psi - v \sin\psi), \qquad y' = y + \Delta t (u \sin\psi + v \cos\psi),
    \qquad \psi' = \psi + \Delta t\, \omega, \qquad u' = u + \Delta t\, a, \\
    v' &= \frac{m v u + \Delta t (l_f k_f - l_r k_r) \omega - \Delta t k_f \delta u - \Delta t m u^2 \omega}
               {m u - \Delta t (k_f + k_r)}, \\
    \omega' &= \frac{I_z \omega u + \Delta t (l_f k_f - l_r k_r) v - \Delta t l_f k_f \delta u}
                    {I_z u - \Delta t (l_f^2 k_f + l_r^2 k_r)}.

The longitudinal speed is kept in ``[0, max_speed]`` (no reversing).

Actions: ``MultiDiscrete([9, 9])``; index ``i`` of the first component adds
``STEERING_INCREMENTS_DEG[i]`` (-0.8:0.2:0.8 deg) to the front-wheel angle, index ``j`` of the
second adds ``ACCELERATION_INCREMENTS[j]`` (-0.2:0.05:0.2 m/s^2) to the acceleration; index 4
changes nothing. The front-wheel angle is clipped to ``±steering_limit`` (10 deg by default:
at 60 km/h and above that already asks for more lateral acceleration than tyres give) and the
acceleration to ``acceleration_limits`` (-6 to 3 m/s^2 by default: hard braking and a brisk
highway acceleration).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from highway_env.vehicle.kinematics import Vehicle

STEERING_INCREMENTS_DEG = np.round(np.arange(-0.8, 0.8001, 0.2), 10)  # [deg per step]
ACCELERATION_INCREMENTS = np.round(np.arange(-0.2, 0.2001, 0.05), 10)  # [(m/s^2) per step]
NO_CHANGE = 4  # action index that leaves the actuator state unchanged
# the increments as Python floats (the same values), for the per-step arithmetic: indexing a numpy array gives numpy
# scalars, whose arithmetic is the same but slower
_STEERING_INCREMENTS_RAD = tuple(math.radians(d) for d in STEERING_INCREMENTS_DEG.tolist())
_ACCELERATION_INCREMENTS = tuple(ACCELERATION_INCREMENTS.tolist())
EGO_COLOR = (50, 200, 0)  # highway-env's ego green


@dataclass(frozen=True)
class BicycleParameters:
    """3-DOF vehicle parameters of the GOPS project (SPEC section 1)."""

    mass: float = 1412.0  # [kg]
    yaw_inertia: float = 1536.7  # [kg m^2]
    front_axle_to_cg: float = 1.06  # [m] l_f
    rear_axle_to_cg: float = 1.85  # [m] l_r
    front_cornering_stiffness: float = -128915.5  # [N/rad] k_f
    rear_cornering_stiffness: float = -85943.6  # [N/rad] k_r

    def steady_state_steering(self, lateral_acceleration: float, speed: float) -> float:
        """The front-wheel angle [rad] at which the car corners steadily with ``lateral_acceleration`` [m/s^2] at
        ``speed`` [m/s] (> 0): :math:`\\delta = a_y (L / u^2 + K)`, with the wheelbase :math:`L = l_f + l_r` and the
        understeer gradient :math:`K = m (l_r / c_f - l_f / c_r) / L` of the linear tyres (:math:`c = -k`, the
        cornering stiffnesses as positive numbers)."""
        wheelbase = self.front_axle_to_cg + self.rear_axle_to_cg
        understeer = self.mass * (self.rear_axle_to_cg / -self.front_cornering_stiffness
                                  - self.front_axle_to_cg / -self.rear_cornering_stiffness) / wheelbase
        return lateral_acceleration * (wheelbase / (speed * speed) + understeer)


class EgoCar(Vehicle):
    """The controlled car, a highway-env ``Vehicle`` with dynamic bicycle dynamics.

    :param road: the road the car drives on
    :param position: initial ``[x, y]`` [m]
    :param speed: initial longitudinal speed [m/s]
    :param heading: initial heading relative to the road [rad]
    :param steering_limit_deg: bound of the front-wheel angle [deg]
    :param acceleration_limits: ``(min, max)`` bounds of the acceleration state [m/s^2]
    :param max_speed: top speed [m/s]
    :param parameters: vehicle parameters
    """

    def __init__(
        self,
        road,
        position,
        speed: float = 0.0,
        heading: float = 0.0,
        steering_limit_deg: float = 10.0,
        acceleration_limits: tuple[float, float] = (-6.0, 3.0),
        max_speed: float = 150.0 / 3.6,
        parameters: BicycleParameters = BicycleParameters(),
    ) -> None:
        super().__init__(road, position, heading, speed)
        self.color = EGO_COLOR
        self.parameters = parameters
        self.steering_limit = math.radians(steering_limit_deg)
        self.acceleration_limits = (float(acceleration_limits[0]), float(acceleration_limits[1]))
        self.max_speed = float(max_speed)
        # the simulated state, as Python floats for speed; position/heading/speed mirror it
        self.x, self.y = float(position[0]), float(position[1])
        self.psi = float(heading)
        self.u = float(speed)
        self.v_lat = 0.0
        self.yaw_rate = 0.0
        self.steering = 0.0
        self.acceleration = 0.0
        p = parameters
        self._kf, self._kr, self._lf, self._lr = (
            p.front_cornering_stiffness, p.rear_cornering_stiffness, p.front_axle_to_cg, p.rear_axle_to_cg,
        )
        self._m, self._iz = p.mass, p.yaw_inertia
        self._extents: tuple[float, tuple[float, float]] | None = None  # (heading, footprint_half_extents())
        self._sync()

    @property
    def speed(self) -> float:
        """Longitudinal speed [m/s]."""
        return self.u

    @speed.setter
    def speed(self, value: float) -> None:
        self.u = float(value)

    def apply_increments(self, steering_index: int, acceleration_index: int) -> None:
        """Integrate one action into the front-wheel angle and acceleration states (clipped)."""
        limit = self.steering_limit
        delta = self.steering + _STEERING_INCREMENTS_RAD[steering_index]
        self.steering = limit if delta > limit else -limit if delta < -limit else delta
        lo, hi = self.acceleration_limits
        acc = self.acceleration + _ACCELERATION_INCREMENTS[acceleration_index]
        self.acceleration = hi if acc > hi else lo if acc < lo else acc

    def step(self, dt: float) -> None:
        """Advance the bicycle model by ``dt`` seconds (semi-implicit, see module docstring)."""
        u, v, w, psi, delta = self.u, self.v_lat, self.yaw_rate, self.psi, self.steering
        kf, kr, lf, lr, m, iz = self._kf, self._kr, self._lf, self._lr, self._m, self._iz
        cos_psi, sin_psi = math.cos(psi), math.sin(psi)
        self.x += dt * (u * cos_psi - v * sin_psi)
        self.y += dt * (u * sin_psi + v * cos_psi)
        self.psi = psi + dt * w
        coupling = lf * kf - lr * kr
        self.v_lat = (m * v * u + dt * coupling * w - dt * kf * delta * u - dt * m * u * u * w) / (
            m * u - dt * (kf + kr)
        )
        self.yaw_rate = (iz * w * u + dt * coupling * v - dt * lf * kf * delta * u) / (
            iz * u - dt * (lf * lf * kf + lr * lr * kr)
        )
        u_new = u + dt * self.acceleration
        self.u = 0.0 if u_new < 0.0 else self.max_speed if u_new > self.max_speed else u_new

    def _sync(self) -> None:
        """Refresh highway-env's ``position``/``heading``/``action`` from the simulated state."""
        self.position[0] = self.x
        self.position[1] = self.y
        self.heading = self.psi
        self.action = {"steering": self.steering, "acceleration": self.acceleration}

    def footprint_half_extents(self) -> tuple[float, float]:
        """Half extents of the car's rotated rectangle along x and y [m] (computed once per heading)."""
        cached = self._extents
        if cached is not None and cached[0] == self.psi:
            return cached[1]
        c, s = abs(math.cos(self.psi)), abs(math.sin(self.psi))
        extents = 0.5 * (self.LENGTH * c + self.WIDTH * s), 0.5 * (self.LENGTH * s + self.WIDTH * c)
        self._extents = (self.psi, extents)
        return extents

    def overlaps(self, x: float, y: float, length: float, width: float) -> bool:
        """Whether the car's rectangle intersects an axis-aligned car at ``(x, y)``.

        Separating-axis test on the two axes of each rectangle (exact for rectangles).
        """
        dx, dy = x - self.x, y - self.y
        hx, hy = self.footprint_half_extents()
        if abs(dx) >= hx + 0.5 * length or abs(dy) >= hy + 0.5 * width:
            return False
        c, s = math.cos(self.psi), math.sin(self.psi)
        along = dx * c + dy * s
        across = -dx * s + dy * c
        ac, as_ = abs(c), abs(s)
        if abs(along) >= 0.5 * self.LENGTH + 0.5 * (length * ac + width * as_):
            return False
        return abs(across) < 0.5 * self.WIDTH + 0.5 * (length * as_ + width * ac)
