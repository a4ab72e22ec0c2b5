"""The 26 indicators of the paper's state table and the observation built from them.

The table (``indicators.csv`` beside this module, a copy of the project's state table) lists
each indicator's name, unit, maximum sensing noise and which networks observe it. Definitions,
all in the paper's units (deg, km/h, m/s^2, m):

- ``delta`` front-wheel angle [deg]; ``V`` longitudinal speed [km/h]; ``A`` longitudinal
  acceleration [m/s^2]; ``phi`` heading relative to the lane direction [deg]. Angles are
  positive towards the right-hand side of the road (towards +y in highway-env coordinates).
- ``D_L = y - y_left_edge`` (positive while the centre is right of the left edge line),
  ``D_M = y - y_middle`` (negative in the left lane, positive in the right lane),
  ``D_R = y_right_edge - y`` (positive while the centre is left of the right edge line) [m].
- ``L_C`` current lane and ``L_D`` destination lane, 0 = left, 1 = right; ``D_D`` distance
  along the road from the car's centre to the destination [m] (negative once passed).
- ``V_LU, V_LL, V_RU, V_RL`` upper and lower speed limits of the left and right lanes [km/h],
  noise-free constants of the road.
- ``D_xy, V_xy, A_xy`` (x = L/R lane, y = F front / B back): bumper-to-bumper gap along the road
  to the nearest car ahead of / behind the ego car's centre in that lane [m] (negative when
  that car overlaps the ego car longitudinally, e.g. alongside during a lane change), its speed
  [km/h] and acceleration [m/s^2]. An absent car, or one beyond the sensing range, is a phantom
  at the sensing range driving at the lane's upper speed limit with zero acceleration.

Observed values get noise ``U[-M * max_noise, +M * max_noise]`` with ``M = noise_scale``;
the true values (for rewards, terminations and metrics) never do.

Network inputs: an observation is the noisy indicator minus its :data:`INPUT_OFFSET`, divided by its
:data:`INPUT_SCALE`: speeds ``(V - 90) / 30`` (60-120 km/h becomes -1..1, 10 km/h of closing speed 0.33),
gaps to other cars ``/ 10`` m, ``D_D / 1000`` m, the rest as they are (:func:`network_input`;
:func:`from_network_input` gives the paper's units back). The paper does not say how its inputs are
scaled; these scales were chosen by measurement (docs/decisions.md#d6): unscaled, speeds of about 100 and gaps
of up to 200 saturate the freshly initialised networks, and gaps divided by 100 leave the last 10 m before a
rear-end collision too small a change in the input for the AP-Net to learn to brake.
"""

from __future__ import annotations

import csv
from importlib import resources

import numpy as np
from gymnasium import spaces

NETWORKS = ("lk_left_sp", "lk_left_ap", "lk_right_sp", "lk_right_ap", "lane_change_left", "lane_change_right", "master")


def _load_table() -> list[dict[str, str]]:
    with resources.files("hrl_highway.envs").joinpath("indicators.csv").open() as f:
        return list(csv.DictReader(f))


TABLE = _load_table()
NAMES: tuple[str, ...] = tuple(row["name"] for row in TABLE)
INDEX = {name: i for i, name in enumerate(NAMES)}
MAX_NOISE = np.array([float(row["max_noise"]) for row in TABLE])
UNITS = {row["name"]: row["unit"] for row in TABLE}
#: indices of the indicators each network observes, in table order
SUBSETS: dict[str, np.ndarray] = {
    net: np.array([i for i, row in enumerate(TABLE) if row[net] == "1"], dtype=np.intp) for net in NETWORKS
}
NEIGHBOUR_SLOTS = (("L", "F"), ("L", "B"), ("R", "F"), ("R", "B"))
# the divisors by indicator name (an indicator not named is divided by 1)
_INPUT_SCALES = {
    "D_D": 1000.0,
    **{name: 30.0 for name in NAMES if UNITS[name] == "km/h"},
    **{f"D_{lane}{side}": 10.0 for lane, side in NEIGHBOUR_SLOTS},
}
#: the gaps to the neighbour cars, the inputs a network may saturate (:func:`gap_input_positions`)
GAP_INDICATORS: tuple[str, ...] = tuple(f"D_{lane}{side}" for lane, side in NEIGHBOUR_SLOTS)
#: per indicator (table order), what a network's input divides it by after subtracting :data:`INPUT_OFFSET`
#: (in the indicator's unit)
INPUT_SCALE = np.array([_INPUT_SCALES.get(name, 1.0) for name in NAMES])
#: per indicator (table order), what a network's input subtracts from it (in the indicator's unit)
INPUT_OFFSET = np.array([90.0 if UNITS[name] == "km/h" else 0.0 for name in NAMES])


def gap_input_positions(network: str) -> list[int]:
    """Where the gaps to other cars (:data:`GAP_INDICATORS`) are in the input of ``network`` (a key of
    :data:`SUBSETS`), in input order."""
    names = [NAMES[i] for i in SUBSETS[network]]
    return [position for position, name in enumerate(names) if name in GAP_INDICATORS]


def network_input(values: np.ndarray, indices: np.ndarray) -> np.ndarray:
    """The float32 network input of an indicator subset: ``(values - INPUT_OFFSET) / INPUT_SCALE`` on ``indices``.

    :param values: all 26 (noisy) indicators in the paper's units
    :param indices: the subset (a value of :data:`SUBSETS`: their offsets and scales are looked up once)
    """
    constants = _SUBSET_CONSTANTS.get(id(indices))
    if constants is not None and constants[0] is indices:
        offset, scale = constants[1], constants[2]
    else:
        offset, scale = INPUT_OFFSET[indices], INPUT_SCALE[indices]
    return ((values[indices] - offset) / scale).astype(np.float32)


#: each subset of :data:`SUBSETS` (by identity) with its offsets and scales, for :func:`network_input`
_SUBSET_CONSTANTS = {id(ix): (ix, INPUT_OFFSET[ix], INPUT_SCALE[ix]) for ix in SUBSETS.values()}


def from_network_input(observation: np.ndarray, indices: np.ndarray) -> np.ndarray:
    """The indicators of a subset in the paper's units from their network input (float64)."""
    return np.asarray(observation, dtype=np.float64) * INPUT_SCALE[indices] + INPUT_OFFSET[indices]


def true_bounds(lane_width: float, sensing_range: float, steering_limit_deg: float,
                acceleration_limits: tuple[float, float], max_speed_kmh: float,
                max_destination: float, road_length: float) -> tuple[np.ndarray, np.ndarray]:
    """Bounds that the noise-free indicators never leave (episodes end within a step of
    leaving the road, so lateral distances stay within 5 m of the road's lines).

    :return: ``(low, high)`` arrays in table order
    """
    w = lane_width
    b = {
        "delta": (-steering_limit_deg, steering_limit_deg),
        "V": (0.0, max_speed_kmh),
        "A": acceleration_limits,
        "phi": (-180.0, 180.0),
        "D_L": (-5.0, 2 * w + 5.0),
        "D_M": (-w - 5.0, w + 5.0),
        "D_R": (-5.0, 2 * w + 5.0),
        "L_C": (0.0, 1.0),
        "L_D": (0.0, 1.0),
        "D_D": (-road_length, max_destination),
    }
    for name in ("V_LU", "V_LL", "V_RU", "V_RL"):
        b[name] = (0.0, 200.0)
    for lane, side in NEIGHBOUR_SLOTS:
        b[f"D_{lane}{side}"] = (-10.0, sensing_range)
        b[f"V_{lane}{side}"] = (0.0, 200.0)
        b[f"A_{lane}{side}"] = (-10.0, 10.0)
    low = np.array([b[n][0] for n in NAMES], dtype=np.float64)
    high = np.array([b[n][1] for n in NAMES], dtype=np.float64)
    return low, high


class IndicatorNoise:
    """Uniform sensing noise ``U[-M * max_noise, M * max_noise]`` for all 26 indicators.

    :param noise_scale: the multiplier ``M`` (0 = no noise)
    :param np_random: the env's random generator
    """

    def __init__(self, noise_scale: float, np_random: np.random.Generator) -> None:
        self.amplitude = noise_scale * MAX_NOISE
        self.enabled = noise_scale > 0
        self.np_random = np_random

    def __call__(self, values: np.ndarray) -> np.ndarray:
        if not self.enabled:
            return values
        return values + self.amplitude * self.np_random.uniform(-1.0, 1.0, len(values))


def box(indices: np.ndarray, low: np.ndarray, high: np.ndarray, noise_scale: float) -> spaces.Box:
    """The float32 Box of an indicator subset's network input, widened by the noise amplitude."""
    margin = noise_scale * MAX_NOISE[indices]
    scale, offset = INPUT_SCALE[indices], INPUT_OFFSET[indices]
    return spaces.Box(
        low=((low[indices] - margin - offset) / scale).astype(np.float32),
        high=((high[indices] + margin - offset) / scale).astype(np.float32),
        dtype=np.float32,
    )
