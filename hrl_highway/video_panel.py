"""The info panel below each frame of a video: the active maneuver, the master's mask, time, speed, lane, destination.

:func:`draw_panel` renders it (pygame, off screen) for the current state of an env and a :class:`PanelState` (what
the simulation does not tell: the master's last choice and mask, the policy's name); :func:`live_state` fills in
what a single-maneuver scenario tells itself (a lane change's hand-over); :func:`compose_frame` puts it below
highway-env's view. Maneuvers are the registry's (:data:`~hrl_highway.envs.registry.MANEUVERS`): one the tables
below do not name is drawn in the text colour with its registry label. :mod:`hrl_highway.video` records the frames.
"""

from __future__ import annotations

from dataclasses import dataclass

import gymnasium as gym
import numpy as np

from hrl_highway.envs import registry
from hrl_highway.envs.driving_task import DrivingTaskEnv
from hrl_highway.envs.highway import format_distance
from hrl_highway.envs.lane_change import LaneChangeEnv
from hrl_highway.envs.lane_keeping import LaneKeepingEnv
from hrl_highway.envs.maneuver_selection import DRIVING_IN_LANE
from hrl_highway.envs.registry import MANEUVER_LABELS, MANEUVERS
from hrl_highway.envs.road import LANE_NAMES
from hrl_highway.episodes import simulation_env

#: the colour of each maneuver's name (keys: :data:`~hrl_highway.envs.registry.MANEUVERS`)
MANEUVER_COLORS: dict[str, tuple[int, int, int]] = {
    "driving_in_lane": (110, 190, 255), "left_lane_change": (255, 175, 60), "right_lane_change": (235, 115, 235),
}
#: the short names of the master's mask chips (others: the registry's label)
MASK_LABELS: dict[str, str] = {
    "driving_in_lane": "in lane", "left_lane_change": "left change", "right_lane_change": "right change",
}
PANEL_HEIGHT = 76  # [px] below highway-env's view

_BACKGROUND, _TEXT, _DIM = (28, 28, 32), (235, 235, 235), (140, 140, 150)
_GOOD, _WARN, _OFF = (90, 200, 110), (255, 150, 50), (70, 70, 78)

@dataclass
class PanelState:
    """What the panel shows besides the live simulation state.

    :param maneuver: index into :data:`MANEUVERS` of the active maneuver, ``None`` for the flat policy
    :param detail: which policy drives (a stage name), in small print beside the maneuver
    :param mask: the master's action mask at its last decision, ``None`` without a master
    :param decisions: master decisions (env steps) so far
    :param title: the policy and where it came from, shown in the panel's corner
    """

    maneuver: int | None = None
    detail: str = ""
    mask: np.ndarray | None = None
    decisions: int = 0
    title: str = ""


def _font(size: int):
    """pygame's default font (made anew each time, 0.1 ms: closing a viewer quits pygame's font module,
    which invalidates fonts kept from before)."""
    import pygame

    if not pygame.font.get_init():
        pygame.font.init()
    return pygame.font.Font(None, size)


def live_state(env: gym.Env, state: PanelState) -> PanelState:
    """``state`` with what the scenario itself tells about the active maneuver (a lane-change env's
    hand-over to driving in lane, the maneuver of a single-maneuver env)."""
    sim = env.unwrapped
    if isinstance(sim, LaneChangeEnv):
        if sim.completed:
            return PanelState(DRIVING_IN_LANE, f"hand-over to {sim.stage.handover}", None, state.decisions,
                              state.title)
        return PanelState(sim.stage.maneuver, sim.stage.name, None, state.decisions, state.title)
    if isinstance(sim, LaneKeepingEnv):
        return PanelState(DRIVING_IN_LANE, registry.lane_keeping_stage(sim.config["lane"]), None, state.decisions,
                          state.title)
    return state


def draw_panel(env: gym.Env, state: PanelState, width: int, height: int = PANEL_HEIGHT) -> np.ndarray:
    """The info panel for the current state of ``env`` as an ``(height, width, 3)`` uint8 image.

    :param env: the recorded env (its simulation gives time, speed, lane and destination)
    :param state: the maneuver and mask to show (see :class:`PanelState`)
    :param width: panel width [px], the frame's
    :param height: panel height [px]
    """
    import pygame

    sim = simulation_env(env)
    surface = pygame.Surface((width, height))
    surface.fill(_BACKGROUND)
    big, small = _font(26), _font(20)
    x, y = 8, 6
    # row 1: the active maneuver
    if state.maneuver is None:
        label, color = "FLAT POLICY", _TEXT
    else:
        name = MANEUVERS[state.maneuver]
        label, color = MANEUVER_LABELS[state.maneuver].upper(), MANEUVER_COLORS.get(name, _TEXT)
    text = big.render(label, True, color)
    surface.blit(text, (x, y))
    detail = state.detail + (f"   decision {state.decisions}" if state.mask is not None else "")
    surface.blit(small.render(detail, True, _DIM), (x + text.get_width() + 12, y + 5))
    clock = big.render(f"t {sim.steps / sim.config['simulation_frequency']:6.2f} s", True, _TEXT)
    surface.blit(clock, (width - clock.get_width() - 8, y))
    # row 2: the master's action mask
    y = 32
    surface.blit(small.render("mask", True, _DIM), (x, y + 3))
    cx = x + 48
    if state.mask is None:
        text = small.render("- (no master)", True, _DIM)
        surface.blit(text, (cx, y + 3))
        cx += text.get_width()
    else:
        cx = x + 48
        for index, allowed in enumerate(state.mask):
            name = MASK_LABELS.get(MANEUVERS[index], MANEUVER_LABELS[index])
            chip = small.render(name, True, (20, 20, 20) if allowed else _DIM)
            box = pygame.Rect(cx, y, chip.get_width() + 14, 20)
            pygame.draw.rect(surface, _GOOD if allowed else _OFF, box, border_radius=4)
            if index == state.maneuver:
                pygame.draw.rect(surface, _TEXT, box.inflate(4, 4), width=2, border_radius=5)
            surface.blit(chip, (cx + 7, y + 3))
            cx = box.right + 10
    if state.title:
        title, room = state.title, width - cx - 24
        while len(title) > 1 and small.size(title)[0] > room:  # a long run folder: keep its end
            title = "..." + title[4:] if title.startswith("...") else "..." + title[1:]
        text = small.render(title, True, _DIM)
        surface.blit(text, (width - text.get_width() - 8, y + 3))
    # row 3: speed, lane and destination
    y = 56
    lane = sim.current_lane()
    lower, upper = sim.lane_limits_kmh[lane]
    speed = sim.vehicle.u * 3.6
    text = small.render(f"V {speed:5.1f} km/h", True, _GOOD if lower <= speed <= upper else _WARN)
    surface.blit(text, (x, y))
    cx = x + text.get_width() + 14
    parts = [f"{LANE_NAMES[lane]} lane {lower:g}-{upper:g} km/h"]
    if isinstance(sim, DrivingTaskEnv):
        distance = sim.destination_x - sim.vehicle.x
        parts.append(f"destination {format_distance(distance, 5)}, {LANE_NAMES[sim.destination_lane]} lane")
    surface.blit(small.render("   ".join(parts), True, _TEXT), (cx, y))
    return np.ascontiguousarray(np.moveaxis(pygame.surfarray.array3d(surface), 0, 1))


def compose_frame(view: np.ndarray, panel: np.ndarray) -> np.ndarray:
    """``view`` above ``panel``, padded with black to even width and height (H.264 in yuv420p needs them).

    :param view: highway-env's frame, ``(h, w, 3)`` uint8
    :param panel: the info panel, ``(p, w, 3)`` uint8
    """
    frame = np.concatenate([view, panel], axis=0)
    pad_h, pad_w = frame.shape[0] % 2, frame.shape[1] % 2
    if pad_h or pad_w:
        frame = np.pad(frame, ((0, pad_h), (0, pad_w), (0, 0)))
    return frame
