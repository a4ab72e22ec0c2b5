"""MP4 videos of evaluation episodes, one frame per 40 Hz simulation step, with an info panel.

``hrl-highway video`` (``make video``) records episodes of a policy:

- ``--policy hrl``: the master over the four maneuvers on ``ManeuverSelection-v0`` (one master step is
  one option of many 40 Hz steps);
- ``--policy flat``: the flat baseline on ``DrivingTask-v0``;
- ``--policy lane_keeping_left`` (``_right``), ``lane_change_left`` (``_right``): one maneuver on its own
  training scenario (a lane change hands over to the driving-in-lane networks of the new lane).

Policies come from a run folder (``--run-dir``, as ``hrl-highway train-all`` writes it; default: the
shipped policies in ``hrl_highway/pretrained/``) or, with ``--stand-ins``, from the hand-written stand-in
controllers (:func:`~hrl_highway.envs.controllers.stand_in_policies`) under the rule-based
:class:`~hrl_highway.envs.controllers.RuleBasedMaster`, a lane change handing over to the env's stand-in, so that a
video needs no training (nor the shipped files). With a run folder, each episode uses the
stage's env config from its ``config.yaml`` (noise, traffic, option lengths, time limit), with the start
and the destination of the ``--protocol``: ``paper`` (the paper's simulation: start on the low-speed
right lane at a random speed, destination 800-1000 m ahead on the same lane) or ``random`` (random
start and destination lanes, 500-1000 m ahead).

Frames: every 40 Hz step of the episode is one frame showing the state after that step, including the
steps inside a master option (through :class:`~hrl_highway.envs.maneuver_selection.ManeuverSelectionEnv`'s
frame hook) and the hand-over steps that a lane-change env runs inside one env step (through
highway-env's ``_automatic_rendering``). Both hooks call a ``RecordVideo``-like object's
``_capture_frame``; :func:`record_episode` installs one. An episode of ``n`` simulation steps is a video
of ``n`` frames, and at ``fps = 40`` it plays in real time.

Each frame (:mod:`hrl_highway.video_panel` draws its panel) is the env's view of the road (:meth:`~hrl_highway.envs.highway.TwoLaneHighwayEnv.render`: the road
scaled to fill it, config ``scaling`` being the zoom, with each lane's limits and the labelled destination
marker) above a panel: the active maneuver in colour (and the policy driving it), the master's action mask
at its last decision (available maneuvers green, the chosen one framed), the simulated time, and the one
status line of the frame: the speed (green within the current lane's limits, orange outside), the current
lane and its limits, and the distance to the destination and its lane (the view's own status line is
turned off while recording). At the default zoom a frame is 1280 x 236 px (the view's 160 px, of which the
road is 90, and the panel's 76). Files are H.264 (libx264), yuv420p, with even frame dimensions, written
under a temporary name and renamed when complete.
"""

from __future__ import annotations

import argparse
import os
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import hrl_highway.envs  # noqa: F401  (registration)
from hrl_highway.agents.policy_store import load_handover_policy, load_maneuver_policies, pretrained_folder
from hrl_highway.envs import registry
from hrl_highway.envs.controllers import RuleBasedMaster, stand_in_policies
from hrl_highway.envs.lane_change import LaneChangeEnv
from hrl_highway.envs.lane_keeping import LaneKeepingEnv
from hrl_highway.envs.maneuver_selection import (
    DRIVING_IN_LANE,
    LEFT_LANE_CHANGE,
    MANEUVERS,
    ManeuverSelectionEnv,
)
from hrl_highway.envs.road import LANE_NAMES, LEFT, RIGHT
from hrl_highway.episodes import PROTOCOLS, Actor, masked_model_actor, policy_actor, simulation_env
from hrl_highway.evaluation import check_stages, check_writable
from hrl_highway.failures import OUTCOME_WORDS, episode_outcome
from hrl_highway.run_folder import load_stage_policy, recorded_env_config, temporary_name
from hrl_highway.video_panel import PanelState, compose_frame, draw_panel, live_state

#: policies the ``video`` command records: env id and the stages whose models it needs; the driving-task policies
#: with a trained master or none (:data:`~hrl_highway.envs.registry.TASK_POLICIES`), then each maneuver on its own
POLICIES: Mapping[str, tuple[str, tuple[str, ...]]] = registry.Derived(lambda: {
    **{name: (task.env_id, task.stages) for name, task in registry.TASK_POLICIES.items() if task.master != "rule"},
    **{stage.name: (stage.env_id, (*stage.prerequisites, stage.name)) for stage in registry.maneuver_stages()},
})
class VideoError(RuntimeError):
    """A video cannot be made (unwritable output, missing policies); raised before any frame is rendered."""


@dataclass(frozen=True)
class VideoInfo:
    """What :func:`record_episode` wrote.

    :param path: the MP4 file
    :param frames: frames written
    :param width: frame width [px]
    :param height: frame height [px]
    :param fps: frame rate of the file (40 = real time)
    :param steps: 40 Hz simulation steps of the episode (the env's own counter; equals ``frames``)
    :param decisions: env steps of the episode (master decisions for ``hrl``)
    :param outcome: how the episode ended, in words
    :param maneuvers: the maneuver shown on each frame (a :data:`MANEUVERS` name, ``None`` for the flat policy)
    """

    path: Path
    frames: int
    width: int
    height: int
    fps: float
    steps: int = 0
    decisions: int = 0
    outcome: str = ""
    maneuvers: tuple[str | None, ...] = field(default=(), repr=False)

    @property
    def duration_s(self) -> float:
        """Playing time of the file [s]."""
        return self.frames / self.fps


# ---------------------------------------------------------------------- recording
class _FrameHook:
    """Takes the place of gymnasium's ``RecordVideo`` in the envs' frame hooks (they call
    ``_capture_frame`` for steps inside an env step, and read ``recording``)."""

    def __init__(self, capture: Callable[[], None]) -> None:
        self._capture = capture
        self.recording = True
        self.frames_per_sec = 0  # set by highway-env, unused: the writer's fps is record_episode's

    def _capture_frame(self) -> None:
        if self.recording:
            self._capture()


def open_writer(path: str | os.PathLike, fps: float):
    """imageio's ffmpeg writer for H.264 (libx264) in yuv420p at ``fps``, frames kept at their size."""
    import imageio

    return imageio.get_writer(
        str(path), format="FFMPEG", mode="I", fps=fps, codec="libx264", pixelformat="yuv420p",
        macro_block_size=2, ffmpeg_log_level="error", ffmpeg_params=["-movflags", "+faststart"],
    )


def record_episode(env: gym.Env, actor: Actor, path: str | os.PathLike, fps: float = 40.0,
                   seed: int | None = None, title: str = "") -> VideoInfo:
    """Run one episode of ``env`` with ``actor`` and write every 40 Hz frame of it to an MP4 file.

    The frame of the state after each simulation step is written (an episode of ``n`` steps gives
    ``n`` frames), with the info panel of :func:`draw_panel` below the env's view, whose own status line is off
    meanwhile (the panel's is the frame's one; config ``status_line`` is restored at the end). The file is
    written under a temporary name beside ``path`` and renamed to ``path`` when complete (replacing a
    file of that name); on an error the temporary file is removed.

    :param env: an env of this project made with ``render_mode="rgb_array"`` (wrappers allowed)
    :param actor: ``actor(observation, env) -> action``
    :param path: the MP4 file to write (its folder must exist)
    :param fps: frame rate of the file; 40 plays in real time
    :param seed: seed of the episode's reset
    :param title: text for the panel's corner (the policy)
    :return: what was written
    :raises ValueError: for an env without ``rgb_array`` rendering or a frame rate that is not positive
    """
    unwrapped = env.unwrapped
    if getattr(unwrapped, "render_mode", None) != "rgb_array":
        raise ValueError(f"record_episode needs an env made with render_mode='rgb_array', got {unwrapped.render_mode!r}")
    if not fps > 0:
        raise ValueError(f"fps must be positive, got {fps!r}")
    path = Path(path)
    tmp = temporary_name(path, path.suffix or ".mp4")  # imageio picks the format by the suffix
    state = PanelState(title=title)
    frames: list[int] = [0]
    shown: list[str | None] = []
    writer = None
    size: tuple[int, int] | None = None

    def capture() -> None:
        current = live_state(env, state)
        view = unwrapped.render()
        frame = compose_frame(view, draw_panel(env, current, view.shape[1]))
        if frame.shape[:2] != size:
            raise RuntimeError(f"frame size changed during the episode: {frame.shape[:2]} after {size}")
        writer.append_data(frame)
        frames[0] += 1
        shown.append(None if current.maneuver is None else MANEUVERS[current.maneuver])

    hook = _FrameHook(capture)
    sim = simulation_env(env)
    status_line = sim.config["status_line"]
    sim.config["status_line"] = False  # one status line per frame: the panel's
    try:
        obs, _ = env.reset(seed=seed)
        unwrapped.set_record_video_wrapper(hook)  # inner steps of options and hand-overs call the hook
        view = unwrapped.render()  # the reset state: creates the viewer, gives the frame size (not written)
        size = compose_frame(view, draw_panel(env, state, view.shape[1])).shape[:2]
        writer = open_writer(tmp, fps)
        master = isinstance(unwrapped, ManeuverSelectionEnv)
        if not master and not isinstance(unwrapped, (LaneKeepingEnv, LaneChangeEnv)):
            state.detail = "no maneuvers: one SP-Net and one AP-Net on all 26 indicators"
        terminated = truncated = False
        info: dict[str, Any] = {}
        while not (terminated or truncated):
            action = actor(obs, env)
            if master:
                mask = unwrapped.action_masks()
                choice = int(np.asarray(action).reshape(-1)[0])
                state.maneuver = choice if 0 <= choice < len(mask) and mask[choice] else DRIVING_IN_LANE
                lane = LANE_NAMES[unwrapped.task.current_lane()]
                state.detail = (registry.lane_keeping_stage(lane) if state.maneuver == DRIVING_IN_LANE else
                                registry.lane_change_stage(LANE_NAMES[LEFT if state.maneuver == LEFT_LANE_CHANGE
                                                                      else RIGHT]))
                state.mask = mask
            state.decisions += 1
            obs, _, terminated, truncated, info = env.step(action)
            capture()  # the step's last frame: the hooks render only the ones before it
        writer.close()
        writer = None
        os.replace(tmp, path)
    except BaseException:
        if writer is not None:
            try:
                writer.close()
            except Exception:  # noqa: BLE001 - the original error matters
                pass
        tmp.unlink(missing_ok=True)
        raise
    finally:
        hook.recording = False
        sim.config["status_line"] = status_line
    return VideoInfo(path=path, frames=frames[0], width=size[1], height=size[0], fps=float(fps),
                     steps=int(simulation_env(env).steps), decisions=state.decisions,
                     outcome=OUTCOME_WORDS[episode_outcome(info, terminated, truncated)], maneuvers=tuple(shown))


# ---------------------------------------------------------------------- policies and checks
def check_policies(run_dir: Path, policy: str, shipped: bool = False) -> None:
    """Fail at once, naming every missing stage and the command that makes it.

    :param run_dir: the run folder
    :param policy: a key of :data:`POLICIES`
    :param shipped: ``run_dir`` is the package's shipped-policy folder (changes the advice)
    :raises VideoError: a stage's models are missing
    """
    try:
        check_stages(run_dir, POLICIES[policy][1], f"the video of --policy {policy}", shipped=shipped, error=VideoError)
    except VideoError as error:
        if shipped:
            raise VideoError(f"{error}, or make a video without training with --stand-ins") from None
        raise


def check_output_dir(out: Path) -> None:
    """Fail at once if videos cannot be written into ``out`` (created later, if missing).

    :raises VideoError: naming ``out`` and why
    """
    check_writable(out, error=VideoError)


def build_episode(policy: str, run_dir: Path | None, protocol: str = "paper") -> tuple[str, dict[str, Any], Actor, str]:
    """The env id, env config, actor and panel title of a ``video`` policy.

    :param policy: a key of :data:`POLICIES`
    :param run_dir: the run folder, ``None`` for the stand-ins (:class:`RuleBasedMaster` over
        :func:`~hrl_highway.envs.controllers.stand_in_policies`)
    :param protocol: a key of :data:`PROTOCOLS` (for ``hrl`` and ``flat``)
    :raises VideoError: ``flat`` with stand-ins (there is no stand-in flat policy)
    """
    env_id, stages = POLICIES[policy]
    if run_dir is None:
        source = "stand-ins"
    else:
        source = "shipped policies" if Path(run_dir) == pretrained_folder() else str(run_dir)
    main_stage = stages[-1]
    task = registry.TASK_POLICIES.get(policy)  # a driving-task policy, or None: one maneuver on its own
    entry = registry.STAGES[main_stage]
    config = {} if run_dir is None else recorded_env_config(run_dir, main_stage)
    if task is not None:
        config.update(PROTOCOLS[protocol])
        title = f"{policy} ({source}), {protocol} protocol"
    else:
        title = f"{policy} ({source})"
    config.update(entry.env_config)
    if run_dir is None:
        if task is not None and task.master is None:
            raise VideoError(f"--stand-ins has no {policy} policy: record the {policy} baseline from a run folder "
                             f"(--run-dir, made by `hrl-highway train {task.stage}`), or use --stand-ins with "
                             f"--policy {registry.HIERARCHY_POLICY}")
        if task is not None:
            config["maneuver_policies"] = stand_in_policies(config.get("lane_width", 3.75))
            return env_id, config, RuleBasedMaster(), title
        stand_ins = stand_in_policies()
        if policy not in stand_ins:
            raise VideoError(f"--stand-ins has no {policy} policy: record it from a run folder (--run-dir)")
        return env_id, config, policy_actor(stand_ins[policy]), title
    if task is not None and task.master is not None:
        config["maneuver_policies"] = load_maneuver_policies(run_dir)
        return env_id, config, masked_model_actor(load_stage_policy(run_dir, task.stage)), title
    if entry.changes_lane:
        config["handover_policy"] = load_handover_policy(main_stage, run_dir)
    return env_id, config, policy_actor(load_stage_policy(run_dir, main_stage)), title


def make_videos(policy: str = "hrl", run_dir: Path | None = None, stand_ins: bool = False, episodes: int = 2,
                seed: int = 0, out: Path = Path("videos"), protocol: str = "paper",
                fps: float = 40.0) -> list[VideoInfo]:
    """Record ``episodes`` episodes (seeds ``seed``, ``seed + 1``, ...) of a policy into ``out``.

    Files are named ``<policy>[-stand-ins]_<protocol>_seed<n>.mp4`` (single maneuvers without the
    protocol). Everything is checked before the first frame: the output folder, the policies' files.

    :param policy: a key of :data:`POLICIES`
    :param run_dir: run folder; ``None``: the shipped policies in ``hrl_highway/pretrained/``
    :param stand_ins: the stand-in controllers and :class:`RuleBasedMaster` instead of trained policies
    :param episodes: number of episodes
    :param seed: seed of the first episode
    :param out: output folder (created if missing)
    :param protocol: start and destination, a key of :data:`PROTOCOLS`
    :param fps: frame rate of the files (40 = real time)
    :raises VideoError: naming what is missing or unwritable
    """
    if policy not in POLICIES:
        raise VideoError(f"unknown policy {policy!r}; allowed: {list(POLICIES)}")
    if protocol not in PROTOCOLS:
        raise VideoError(f"unknown protocol {protocol!r}; allowed: {list(PROTOCOLS)}")
    if episodes < 1:
        raise VideoError(f"--episodes must be at least 1, got {episodes}")
    if not 1 <= fps <= 240:
        raise VideoError(f"--fps must be in 1..240 (40 = real time), got {fps:g}")
    out = Path(out)
    check_output_dir(out)
    if stand_ins:
        run_dir = None
    else:
        shipped = run_dir is None
        run_dir = pretrained_folder() if shipped else Path(run_dir)
        check_policies(run_dir, policy, shipped=shipped)
    env_id, config, actor, title = build_episode(policy, run_dir, protocol)
    try:
        import imageio_ffmpeg

        imageio_ffmpeg.get_ffmpeg_exe()
    except (ImportError, RuntimeError) as error:
        raise VideoError(f"no ffmpeg for writing MP4 files ({error}): pip install imageio-ffmpeg") from error
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise VideoError(f"cannot write videos to {out}: {error}") from error
    name = policy + ("-stand-ins" if stand_ins else "") + (f"_{protocol}" if policy in registry.TASK_POLICIES else "")
    env = gym.make(env_id, config=config, render_mode="rgb_array")
    written = []
    try:
        for episode in range(episodes):
            episode_seed = seed + episode
            written.append(record_episode(env, actor, out / f"{name}_seed{episode_seed}.mp4", fps=fps,
                                          seed=episode_seed, title=f"{title}, seed {episode_seed}"))
    finally:
        env.close()
    return written


# ---------------------------------------------------------------------- command line
def _video_command(args: argparse.Namespace) -> int:
    started = time.perf_counter()
    for info in make_videos(args.policy, args.run_dir, args.stand_ins, args.episodes, args.seed, args.out,
                            args.protocol, args.fps):
        print(f"{info.path}  ({info.frames} frames, {info.width}x{info.height}, {info.fps:g} fps, "
              f"{info.duration_s:.1f} s, {info.outcome})", flush=True)
    print(f"done in {time.perf_counter() - started:.1f} s", flush=True)
    return 0


def add_video_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register the ``video`` sub-command on the CLI's sub-parsers.

    :param subparsers: what ``parser.add_subparsers()`` returned
    :return: the sub-command's parser
    """
    parser = subparsers.add_parser(
        "video", help="MP4 videos of evaluation episodes (every 40 Hz frame, with the active maneuver)",
        description="Record evaluation episodes as MP4 (H.264) files, one frame per 40 Hz simulation step, "
                    "with a panel showing the active maneuver, the master's action mask, speed, lane limits "
                    "and the distance to the destination. Prints the paths it wrote.")
    parser.add_argument("--policy", choices=list(POLICIES), default="hrl",
                        help="hrl = master over the maneuvers (default), flat = the flat baseline, or one maneuver")
    source = parser.add_mutually_exclusive_group()
    source.add_argument("--run-dir", type=Path, default=None,
                        help="run folder of trained stages (default: the shipped hrl_highway/pretrained/)")
    source.add_argument("--stand-ins", action="store_true",
                        help="stand-in controllers and a rule-based master: no training needed")
    parser.add_argument("--episodes", type=int, default=2, help="episodes, one file each (default 2)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the first episode (default 0)")
    parser.add_argument("--protocol", choices=list(PROTOCOLS), default="paper",
                        help="start and destination of hrl and flat episodes: paper = start on the right lane, "
                             "destination 800-1000 m ahead on it (default); random = random lanes, 500-1000 m")
    parser.add_argument("--out", type=Path, default=Path("videos"), help="output folder (default: videos)")
    parser.add_argument("--fps", type=float, default=40.0, help="frame rate; 40 = real time (default 40)")
    parser.set_defaults(func=_video_command)
    return parser
