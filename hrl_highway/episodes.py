"""Driving one episode: the actors, one driving task and its measures, one maneuver episode on its own scenario.

An **actor** (:data:`Actor`, ``actor(observation, env) -> action``) is what these loops call each env step; it may
read the env, e.g. the options env's action masks. :func:`policy_actor` makes one of a policy
(``policy(observation) -> action``), :func:`masked_model_actor` of a maskable master.

- **any env** (:func:`run_episodes`): episodes on consecutive seeds, one record each (return, length, simulated
  time, collision, lane departure, mean speed, time over the speed limit, success or destination where the env
  reports them);
  :func:`summarize` turns the records into rates and means. The training pipeline's short per-stage evaluations
  (model selection, the stage's own evaluation) are these.
- **a driving task** (:func:`drive_task`, everything it depends on in a :class:`TaskSetting`): H-RL (the master
  over the frozen maneuvers on ``ManeuverSelection-v0``) or the flat baseline (one SP-Net and one AP-Net on
  ``DrivingTask-v0``) drives one task of a protocol (:data:`PROTOCOLS`: ``paper``, start on the low-speed right
  lane at a random speed, destination 800-1000 m ahead on the same lane; ``random``, random lanes, 500-1000 m).
  The options env reports every 40 Hz step of an option to a step observer (:class:`_Tracer`), so a task is
  measured per 40 Hz step whether the master or the flat networks drive it. Per task (:data:`TASK_COLUMNS`):
  destination reached, collision, driving time, mean speed, share of time over the speed limit
  (:func:`over_speed_limit`), total task reward (undiscounted, SPEC section 4), lane changes, share of time in the
  high-speed lane, and the lane changes the master chose: attempts, timeouts (no
  completion within the options env's ``lane_change_timeout``; the master drives on from the source lane) and
  failures (a collision or a lane line crossed before completion or within :data:`HANDOVER_STEPS` after it: the
  lane-change scenarios' rule, with the options env's ``lane_change_handover_steps`` as the hand-over, or the
  master's next options where that is shorter; the car's centre leaving the new lane in the hand-over fails it
  too). A success is an attempt that is neither. With ``trace``, every 40 Hz step's position, maneuver, reward
  and :data:`TRACE_INDICATORS` too (:data:`TRACE_COLUMNS`).
- **a maneuver episode** (:func:`maneuver_episode`): driving in lane on its lane for ``duration`` steps (t_max =
  5000), or a lane change with its hand-over (:data:`MANEUVER_COLUMNS`): collisions, lane departures, lane-change
  success and duration, mean speed and share of steps over the speed limit.

Step counts and times are the simulation's (:func:`simulation_env`: the options env's driving task, else the env
itself), at 40 Hz. Many tasks and episodes over worker processes, and the files they fill, are
:mod:`hrl_highway.evaluation`'s.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

import hrl_highway.envs  # noqa: F401  (registration)
from hrl_highway.agents.numpy_policy import NumpyPolicy
from hrl_highway.envs import registry
from hrl_highway.envs.lane_change import LaneChangeEnv
from hrl_highway.envs.registry import TASK_POLICIES
from hrl_highway.envs.road import KMH, LANE_NAMES, LEFT, RIGHT
from hrl_highway.failures import COURTESY_KEYS, classify_failure, episode_outcome

#: start and destination of each protocol (DrivingTask config keys)
PROTOCOLS: dict[str, dict[str, Any]] = {
    "paper": {"start_lane": "right", "destination_lane": "same", "destination_distance": [800.0, 1000.0]},
    "random": {"start_lane": "random", "destination_lane": "random", "destination_distance": [500.0, 1000.0]},
}
#: columns of ``tasks.csv``, one row per driving task
TASK_COLUMNS = (
    "policy", "mask", "protocol", "task", "seed", "noise_scale", "reached_destination", "collision", "outcome",
    "failure", "driving_time_s", "mean_speed_kmh", "over_speed_limit_share", "max_over_speed_limit_kmh",
    "total_reward", "lane_changes",
    "high_speed_lane_share", "overtook", "steps",
    "decisions", "lane_change_attempts", "lane_change_timeouts", "lane_change_failures", "discourteous_lane_changes",
    *COURTESY_KEYS, "start_lane", "destination_lane", "destination_distance_m",
)
#: 40 Hz steps after a lane change's completion within which a collision or a line crossing fails it: the
#: lane-change scenarios' hand-over (SPEC section 4)
HANDOVER_STEPS: int = LaneChangeEnv.default_config()["handover_steps"]
#: columns of ``maneuvers.csv``, one row per maneuver episode
MANEUVER_COLUMNS = (
    "stage", "episode", "seed", "noise_scale", "steps", "collision", "lane_departure", "clean", "success",
    "courteous_success", "failure", *COURTESY_KEYS, "lane_change_duration_s", "mean_speed_kmh",
    "over_speed_limit_share", "max_over_speed_limit_kmh", "max_speed_up_over_limit_kmh", "mean_abs_offset_m",
    "return",
)
#: indicators (noise-free) kept per 40 Hz step in ``traces.csv``: the ego car and its four neighbours
TRACE_INDICATORS = ("delta", "V", "A", "D_M", "D_LF", "V_LF", "D_LB", "V_LB", "D_RF", "V_RF", "D_RB", "V_RB", "D_D")
#: columns of ``traces.csv``
TRACE_COLUMNS = ("policy", "protocol", "task", "t_s", "x_m", "y_m", "lane", "maneuver", "reward", *TRACE_INDICATORS)


#: an actor, what an evaluation loop calls each env step: ``actor(observation, env) -> action`` (it may read the env,
#: e.g. its action masks); a policy, ``policy(observation) -> action``, becomes one through :func:`policy_actor`
Actor = Callable[[Any, gym.Env], Any]


# ---------------------------------------------------------------------- episodes of the pipeline's evaluation
def run_episodes(
    env_id: str,
    env_config: dict[str, Any],
    actor: Actor,
    episodes: int,
    seed: int = 0,
) -> list[dict[str, Any]]:
    """Run ``episodes`` episodes (seeds ``seed``, ``seed + 1``, ...) and return one record each.

    :param env_id: gymnasium id
    :param env_config: the env's config
    :param actor: ``actor(observation, env) -> action``
    :param episodes: number of episodes
    :param seed: seed of the first episode
    :return: per episode: ``return``, ``length`` (env steps), ``duration_s`` (simulated), ``crashed``,
        ``lane_departure``, ``mean_speed_kmh``, ``over_speed_limit_share`` (of the env steps; the options env's at
        the end of each decision), ``max_speed_up_over_limit_kmh`` (the most the car drove above both its lane's
        upper limit and its start speed, :func:`speed_over_limit`, at the same steps), for driving in lane ``mean_abs_offset_m`` (from the lane centre, per env step,
        as :func:`maneuver_episode`'s) and, where the env reports them, ``success``,
        ``reached_destination``
    """
    env = gym.make(env_id, config=env_config)
    sim = env.unwrapped
    keeping = getattr(sim, "lane_index", None)  # driving in lane: the lane whose centre it should keep
    world = simulation_env(env)
    records = []
    for episode in range(episodes):
        obs, _ = env.reset(seed=seed + episode)
        total, length, speeds, offsets, over, sped_up = 0.0, 0, [], [], 0, 0.0
        start_kmh = simulation_env(env).vehicle.u / KMH
        while True:
            obs, reward, terminated, truncated, info = env.step(actor(obs, env))
            total += float(reward)
            length += 1
            speeds.append(float(info["speed"]) * 3.6)
            over += over_speed_limit(world)
            sped_up = max(sped_up, speed_over_limit(world, start_kmh))
            if keeping is not None:
                offsets.append(abs(sim.vehicle.y - sim.road.lane_center(keeping)))
            if terminated or truncated:
                break
        simulation = simulation_env(env)
        record = {
            "return": total,
            "length": length,
            "duration_s": simulation.steps / simulation.config["simulation_frequency"],
            "crashed": bool(info.get("crashed", False)),
            "lane_departure": bool(info.get("lane_departure", False)),
            "mean_speed_kmh": float(np.mean(speeds)),
            "over_speed_limit_share": over / length,
            "max_speed_up_over_limit_kmh": sped_up,
        }
        if keeping is not None:
            record["mean_abs_offset_m"] = float(np.mean(offsets))
        for key in ("success", "reached_destination"):
            if key in info:
                record[key] = bool(info[key])
        records.append(record)
    env.close()
    return records


def summarize(records: list[dict[str, Any]]) -> dict[str, float]:
    """Rates and means over episode records (keys present in every record)."""
    summary: dict[str, float] = {"episodes": float(len(records))}
    if not records:
        return summary
    for key in ("return", "length", "duration_s", "mean_speed_kmh", "mean_abs_offset_m"):
        if all(key in r for r in records):
            summary[f"mean_{key}" if not key.startswith("mean") else key] = float(np.mean([r[key] for r in records]))
    if all("over_speed_limit_share" in r for r in records):  # a share of steps, averaged over the episodes
        summary["over_speed_limit_share"] = float(np.mean([r["over_speed_limit_share"] for r in records]))
    if all("max_speed_up_over_limit_kmh" in r for r in records):  # the worst episode's
        summary["max_speed_up_over_limit_kmh"] = float(max(r["max_speed_up_over_limit_kmh"] for r in records))
    for key in ("crashed", "lane_departure", "success", "reached_destination"):
        values = [r[key] for r in records if key in r]
        if values:
            summary[f"{key}_rate"] = float(np.mean(values))
    return summary


def policy_actor(policy: Callable[[Any], Any]) -> Actor:
    """Adapt ``policy(observation) -> action`` to :func:`run_episodes`."""
    return lambda obs, env: policy(obs)


def masked_model_actor(model) -> Actor:
    """Adapt a maskable master (an SB3 model or a :class:`~hrl_highway.agents.numpy_policy.NumpyPolicy`;
    deterministic, with the env's action masks) to :func:`run_episodes`."""

    def actor(obs, env):
        masks = env.unwrapped.action_masks()
        if isinstance(model, NumpyPolicy):  # deterministic by construction
            return int(model.predict(obs, action_masks=masks))
        action, _ = model.predict(obs, deterministic=True, action_masks=masks)
        return int(action)

    return actor


def simulation_env(env: gym.Env):
    """The env that simulates at 40 Hz: the options env's driving task, or the env itself."""
    unwrapped = env.unwrapped
    return getattr(unwrapped, "task", None) or unwrapped


def over_speed_limit(sim) -> bool:
    """Whether the ego car of ``sim`` (a :func:`simulation_env`) drives faster than the upper speed limit of the lane
    its centre is in (left 120, right 100 km/h)."""
    return sim.vehicle.u / KMH > sim.lane_limits_kmh[sim.current_lane()][1]


def speed_over_limit(sim, start_kmh: float = 0.0) -> float:
    """By how much [km/h] the ego car of ``sim`` drives faster than the upper speed limit of its lane (0 within it).

    :param start_kmh: with the car's speed at the episode's start, by how much it drives faster than both that
        limit and its start: the excess of its own making. A car that starts above the limit (the right lane's
        scenario starts at up to 120 km/h, as a right lane change hands it over) is not over it by its own doing
        until it speeds up (docs/decisions.md#d27).
    """
    return max(0.0, sim.vehicle.u / KMH - max(sim.lane_limits_kmh[sim.current_lane()][1], start_kmh))


# ---------------------------------------------------------------------- one driving task, one maneuver episode
@dataclass
class TaskSetting:
    """Everything one driving task depends on.

    :param policy: ``"hrl"``, ``"flat"`` or ``"rule"`` (:data:`TASK_POLICIES`)
    :param protocol: a key of :data:`PROTOCOLS`
    :param task: index of the task within its protocol
    :param seed: the env's seed
    :param noise_scale: M
    :param trace: keep every 40 Hz step
    :param mask: the options env's ``mask`` (``"lanes"`` or ``"safe"``) for ``hrl`` and ``rule``; ``None``: the
        master stage's own (its ``config.yaml``), else the env's default
    """

    policy: str
    protocol: str
    task: int
    seed: int
    noise_scale: float
    trace: bool = False
    mask: str | None = None


class _Tracer:
    """Collects the per-40-Hz-step quantities of a driving task (lane, speed, maneuver, reward, neighbours)."""

    def __init__(self, keep: bool) -> None:
        self.keep = keep
        self.lanes: list[int] = []
        self.speeds: list[float] = []
        self.over_limit = 0  # steps over the speed limit of the car's lane
        self.max_over_limit = 0.0  # [km/h] the most it drove above that limit
        self.rewards: list[float] = []
        self.rows: list[dict[str, Any]] = []
        self.maneuver = ""  # the stage that drove the last step

    def __call__(self, sim, maneuver: str, reward: float) -> None:
        self.maneuver = maneuver
        lane = sim.current_lane()
        self.lanes.append(lane)
        self.speeds.append(sim.vehicle.u * 3.6)
        self.over_limit += over_speed_limit(sim)
        self.max_over_limit = max(self.max_over_limit, speed_over_limit(sim))
        self.rewards.append(float(reward))
        if self.keep:
            indicators = sim.indicators()
            row = {"t_s": sim.steps / sim.config["simulation_frequency"], "x_m": float(sim.vehicle.x),
                   "y_m": float(sim.vehicle.y),
                   "lane": LANE_NAMES[lane], "maneuver": maneuver, "reward": float(reward)}
            row.update({name: float(indicators[name]) for name in TRACE_INDICATORS})
            self.rows.append(row)


def drive_task(env: gym.Env, actor: Actor, setting: TaskSetting) -> tuple[dict, list[dict]]:
    """Drive one task to its end; return its ``tasks.csv`` row and (if ``setting.trace``) its trace rows.

    :param env: ``ManeuverSelection-v0`` (H-RL) or ``DrivingTask-v0`` (flat), configured for the protocol
    :param actor: ``actor(observation, env) -> action``
    :param setting: the task
    """
    tracer = _Tracer(setting.trace)
    unwrapped = env.unwrapped
    options_env = hasattr(unwrapped, "step_observer")
    if options_env:
        unwrapped.step_observer = tracer
    obs, _ = env.reset(seed=setting.seed)
    sim = simulation_env(env)
    start_lane, start_x, decisions = sim.current_lane(), float(sim.vehicle.x), 0
    attempts, timeouts, failures, completed_at = 0, 0, 0, None  # master-chosen lane changes; last completion step
    courtesies: list[dict[str, Any]] = []  # of the changes that did not time out
    try:
        while True:
            obs, reward, terminated, truncated, info = env.step(actor(obs, env))
            decisions += 1
            if not options_env:
                tracer(sim, TASK_POLICIES[setting.policy].stage, float(reward))  # the network pair that drove
            elif registry.STAGES[info["maneuver"]].changes_lane and info["option_end"] != "truncated":
                attempts += 1
                timeouts += info["option_end"] == "timeout"
                unsafe = info["option_end"] == "left_lane" or (
                    info["option_end"] == "terminated" and bool(info.get("crashed") or info.get("lane_departure")))
                failures += unsafe
                if info["option_end"] != "timeout":
                    courtesies.append({k: info[k] for k in (*COURTESY_KEYS, "courteous")})
                handed_over = not unsafe and (info["handover_steps"] > 0 or info["option_end"] == "completed")
                completed_at = sim.steps - info["handover_steps"] if handed_over else None
            if terminated or truncated:
                break
        # a change completed within the hand-over window of the task's end fails with a collision or departure
        if completed_at is not None and sim.steps - completed_at <= HANDOVER_STEPS:
            failures += bool(info.get("crashed") or info.get("lane_departure"))
    finally:
        if options_env:
            unwrapped.step_observer = None
    lanes = np.asarray(tracer.lanes)
    visited = np.concatenate([[start_lane], lanes])
    visited = visited[np.concatenate([[True], np.diff(visited) != 0])].tolist()  # the lanes in the order driven
    frequency = sim.config["simulation_frequency"]
    reached = bool(info.get("reached_destination", False))
    row = {
        "policy": setting.policy, "mask": unwrapped.config["mask"] if options_env else "-",
        "protocol": setting.protocol, "task": setting.task, "seed": setting.seed,
        "noise_scale": setting.noise_scale,
        "reached_destination": reached,
        "collision": bool(info.get("crashed", False)),
        "outcome": episode_outcome(info, terminated, truncated),
        "failure": classify_failure(info, tracer.maneuver, reached, truncated),
        "driving_time_s": sim.steps / frequency,
        "mean_speed_kmh": float(np.mean(tracer.speeds)),
        "over_speed_limit_share": tracer.over_limit / len(tracer.speeds),
        "max_over_speed_limit_kmh": tracer.max_over_limit,
        "total_reward": float(np.sum(tracer.rewards)),
        "lane_changes": int(np.count_nonzero(np.diff(np.concatenate([[start_lane], lanes])))),
        "high_speed_lane_share": float(np.mean(lanes == LEFT)),
        # driven as in the paper: from the low-speed lane to the high-speed lane and back, then reached
        "overtook": reached and visited == [RIGHT, LEFT, RIGHT],
        "steps": int(sim.steps),
        "decisions": decisions if options_env else 0,
        "lane_change_attempts": attempts,
        "lane_change_timeouts": timeouts,
        "lane_change_failures": failures,
        "discourteous_lane_changes": sum(not c["courteous"] for c in courtesies),
        **_courtesy_extremes(courtesies),
        "start_lane": LANE_NAMES[start_lane],
        "destination_lane": LANE_NAMES[sim.destination_lane],
        "destination_distance_m": float(sim.destination_x - start_x),
    }
    trace = [{"policy": setting.policy, "protocol": setting.protocol, "task": setting.task, **r} for r in tracer.rows]
    return row, trace


def _courtesy_extremes(courtesies: list[dict[str, Any]]) -> dict[str, Any]:
    """The strongest follower braking and the smallest time gaps over a task's lane changes ("" without any)."""
    if not courtesies:
        return dict.fromkeys(COURTESY_KEYS, "")
    return {"follower_max_braking": max(c["follower_max_braking"] for c in courtesies),
            "min_time_gap_behind_s": min(c["min_time_gap_behind_s"] for c in courtesies),
            "min_time_gap_ahead_s": min(c["min_time_gap_ahead_s"] for c in courtesies)}


def maneuver_episode(env: gym.Env, policy: Callable[[Any], Any], stage: str, episode: int, seed: int,
                     noise_scale: float) -> dict[str, Any]:
    """One episode of a maneuver on its own scenario; its ``maneuvers.csv`` row.

    Driving in lane runs to the env's ``duration`` (t_max) unless it collides or departs; a lane change
    runs to its end (success or failure after the hand-over, or the time limit). ``lane_change_duration_s``
    is the time from the start to completion (the centre crossing the middle line), empty if never completed.
    """
    obs, _ = env.reset(seed=seed)
    sim = env.unwrapped
    total, speeds, offsets, steps, completed_at, over, most, sped_up = 0.0, [], [], 0, None, 0, 0.0, 0.0
    start_kmh = sim.vehicle.u / KMH
    keeping = getattr(sim, "lane_index", None)  # driving in lane: the lane whose centre it should keep
    while True:
        obs, reward, terminated, truncated, info = env.step(policy(obs))
        total += float(reward)
        steps += 1
        speeds.append(float(info["speed"]) * 3.6)
        over += over_speed_limit(sim)
        most = max(most, speed_over_limit(sim))
        sped_up = max(sped_up, speed_over_limit(sim, start_kmh))
        if keeping is not None:
            offsets.append(abs(sim.vehicle.y - sim.road.lane_center(keeping)))
        if completed_at is None and info.get("completed"):
            completed_at = steps
        if terminated or truncated:
            break
    collision, departure = bool(info.get("crashed", False)), bool(info.get("lane_departure", False))
    frequency = sim.config["policy_frequency"]
    lane_change = "success" in info
    succeeded = bool(info["success"]) if lane_change else not (collision or departure)
    return {
        "stage": stage, "episode": episode, "seed": seed, "noise_scale": noise_scale, "steps": int(sim.steps),
        "collision": collision, "lane_departure": departure, "clean": not (collision or departure),
        "success": succeeded if lane_change else "",
        "courteous_success": succeeded and bool(info["courteous"]) if lane_change else "",
        "failure": classify_failure(info, stage, succeeded, truncated),
        **{k: info[k] if lane_change else "" for k in COURTESY_KEYS},
        "lane_change_duration_s": "" if completed_at is None else completed_at / frequency,
        "mean_speed_kmh": float(np.mean(speeds)), "over_speed_limit_share": over / steps,
        "max_over_speed_limit_kmh": most, "max_speed_up_over_limit_kmh": sped_up,
        "mean_abs_offset_m": float(np.mean(offsets)) if offsets else "",
        "return": total,
    }
