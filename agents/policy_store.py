"""The policy store: the frozen maneuver networks of a run folder, or of the shipped policies, as numpy policies.

A run folder (``hrl-highway train-all``'s ``runs/``, or the shipped ``hrl_highway/pretrained/``) has one
sub-folder per stage holding ``lateral.zip`` and ``longitudinal.zip`` (plain SB3 ``A2C`` files, as
:class:`~hrl_highway.agents.maneuver_a2c.ManeuverA2C` saves them) and, beside them, ``lateral.npz`` /
``longitudinal.npz`` exports of :class:`~hrl_highway.agents.numpy_policy.NumpyPolicy`, used instead when they are
not older than the zip. :func:`load_network` loads and checks one network, :func:`load_stage_networks` a stage's
pair as :class:`ManeuverNetworks`, a policy ``observation dict -> [steer, accel]`` run by numpy (no torch per step,
nor at all with ``.npz`` exports).

The scenarios take policies as callables and never open files; their two config keys for frozen networks get them
from here, of a run folder or (``None``) of the shipped policies:

- ``ManeuverSelection-v0``'s ``maneuver_policies``: :func:`load_maneuver_policies`, e.g.
  ``{"maneuver_policies": load_maneuver_policies("runs")}``;
- the lane changes' ``handover_policy``: :func:`load_handover_policy`, e.g.
  ``{"handover_policy": load_handover_policy("lane_change_left")}`` (the shipped ``lane_keeping_left``).

An env made in a subprocess worker gets these policies with its pickled config: the envs of one worker share
the policy objects of one config, so their requests batch together (:class:`ManeuverNetworks.batch_key`).
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from importlib import resources
from pathlib import Path

import numpy as np

from hrl_highway.agents.numpy_policy import NumpyPolicy, StackedPolicies
from hrl_highway.envs import registry
from hrl_highway.envs.highway import N_ACCELERATION, N_STEERING
from hrl_highway.envs.indicators import SUBSETS

#: maneuver-policy stages: driving in lane on each lane, lane change into each lane
MANEUVER_STAGES = registry.MANEUVER_STAGES
ROLES = registry.ROLES
#: number of actions of each role's network: steering-increment and acceleration-increment indices
ROLE_ACTIONS = {"lateral": N_STEERING, "longitudinal": N_ACCELERATION}


class ManeuverNetworks:
    """The frozen SP-Net and AP-Net of one stage as a policy: observation dict -> ``[steer, accel]``.

    Networks of the same hidden sizes (the paper's) are evaluated together, one stacked matrix product per layer
    (:class:`~hrl_highway.agents.numpy_policy.StackedPolicies`).

    :param lateral: the SP-Net, on ``observation["lateral"]``, answering the steering-increment index
    :param longitudinal: the AP-Net, on ``observation["longitudinal"]``, answering the acceleration-increment index
    :param files: where each network was loaded from (for messages and inspection)
    """

    def __init__(self, lateral: NumpyPolicy, longitudinal: NumpyPolicy, files: dict[str, Path] | None = None) -> None:
        self.lateral = lateral
        self.longitudinal = longitudinal
        self.files = dict(files or {})
        self._stacked = _stacked_pair(lateral, longitudinal)

    def __call__(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        if self._stacked is not None:
            return self._stacked.predict([observation["lateral"][None], observation["longitudinal"][None]])[:, 0]
        return np.array(
            [int(self.lateral.predict(observation["lateral"])), int(self.longitudinal.predict(observation["longitudinal"]))],
            dtype=np.int64,
        )

    @property
    def batch_key(self) -> tuple[int, int]:
        """The two networks' identities: pairs of the same networks (shared by :func:`load_network`'s cache, and by
        the envs of a worker that got them in one pickled config) batch together
        (:func:`~hrl_highway.envs.policy_requests.drive_lockstep`)."""
        return id(self.lateral), id(self.longitudinal)

    def predict_batch(self, observations: Sequence[dict[str, np.ndarray]]) -> np.ndarray:
        """``[steer, accel]`` for each observation dict, one forward pass per network: ``(len(observations), 2)``,
        row ``i`` equal to ``self(observations[i])``.

        :param observations: observation dicts with ``"lateral"`` and ``"longitudinal"`` arrays
        """
        lateral = np.stack([o["lateral"] for o in observations])
        longitudinal = np.stack([o["longitudinal"] for o in observations])
        if self._stacked is not None:
            return self._stacked.predict([lateral, longitudinal]).T
        return np.stack([self.lateral.predict(lateral), self.longitudinal.predict(longitudinal)], axis=1)


#: the stacked evaluation of each pair of networks (:class:`StackedPolicies`), shared by the pairs of a process
_STACKED_PAIRS: dict[tuple[int, int], StackedPolicies] = {}


def _stacked_pair(lateral: NumpyPolicy, longitudinal: NumpyPolicy) -> StackedPolicies | None:
    """Both networks as one :class:`StackedPolicies` (one matrix product per layer for the two), or ``None`` if their
    shapes differ; made once per pair of network objects."""
    key = (id(lateral), id(longitudinal))
    if key not in _STACKED_PAIRS:
        if StackedPolicies.incompatibility([lateral, longitudinal]):
            return None
        _STACKED_PAIRS[key] = StackedPolicies([lateral, longitudinal])  # holds both: their ids stay theirs
    return _STACKED_PAIRS[key]


#: the subsets of every stage whose networks :func:`load_network` loads: the maneuvers and the flat baseline
NETWORK_SUBSETS: Mapping[str, tuple[str, str]] = registry.Derived(
    lambda: {name: stage.networks for name, stage in registry.STAGES.items() if not stage.option_policy})


def stage_spaces(stage: str, role: str) -> tuple[int, int]:
    """``(observation size, number of actions)`` the ``role`` network of ``stage`` must have."""
    subset = NETWORK_SUBSETS[stage][ROLES.index(role)]
    return len(SUBSETS[subset]), ROLE_ACTIONS[role]


def _describe(policy: NumpyPolicy) -> tuple[str, str]:
    obs = f"Box(shape={policy.obs_shape})"
    if policy.discrete:
        return obs, f"Discrete({int(policy.nvec[0])})"
    return obs, f"MultiDiscrete({policy.nvec.tolist()})"


def load_network(folder: str | os.PathLike, stage: str, role: str) -> tuple[NumpyPolicy, Path]:
    """Load and check the ``role`` network of ``stage`` from a run folder.

    ``<folder>/<stage>/<role>.npz`` (a :meth:`NumpyPolicy.save_npz` export, loaded without torch) is used
    when it exists and is not older than ``<role>.zip`` (always, in the shipped ``hrl_highway/pretrained/``);
    otherwise ``<role>.zip`` (an SB3 file) is read once with :meth:`NumpyPolicy.from_zip`.

    :param folder: the run folder
    :param stage: a key of :data:`NETWORK_SUBSETS` (one of :data:`MANEUVER_STAGES`, or ``"flat"``)
    :param role: ``"lateral"`` or ``"longitudinal"``
    :return: the policy and the file it came from
    :raises FileNotFoundError: naming the file when neither exists
    :raises ValueError: naming both spaces and the file when the network does not fit the stage
    """
    policy, path = _load_file(folder, stage, role, f"the {role} network")
    n_obs, n_actions = stage_spaces(stage, role)
    if policy.obs_shape != (n_obs,) or not policy.discrete or int(policy.nvec[0]) != n_actions:
        got_obs, got_action = _describe(policy)
        raise ValueError(
            f"{path}: the {role} network of stage {stage!r} must take Box(shape=({n_obs},)) and output "
            f"Discrete({n_actions}), but this model takes {got_obs} and outputs {got_action}"
        )
    return policy, path


#: the file name (``.zip`` / ``.npz``) of a stage learned as one network deciding both increments
SINGLE_NETWORK = "policy"


def load_single_network(folder: str | os.PathLike, stage: str) -> tuple[NumpyPolicy, Path]:
    """Load and check the one network of a stage learned as a single network (``<folder>/<stage>/policy.npz`` or
    ``policy.zip``, chosen as :func:`load_network` chooses): ``Box`` of the stage's indicator subset ->
    ``MultiDiscrete([steering, acceleration])``, a policy ``observation -> [steer, accel]``.

    :param folder: the run folder
    :param stage: a key of :data:`NETWORK_SUBSETS` whose two subsets are the same (the flat baseline's)
    :return: the policy and the file it came from
    :raises FileNotFoundError: naming the file when neither exists
    :raises ValueError: naming both spaces and the file when the network does not fit the stage
    """
    policy, path = _load_file(folder, stage, SINGLE_NETWORK, "the network")
    n_obs = len(SUBSETS[NETWORK_SUBSETS[stage][0]])
    nvec = [ROLE_ACTIONS[role] for role in ROLES]
    if policy.obs_shape != (n_obs,) or policy.discrete or policy.nvec.tolist() != nvec:
        got_obs, got_action = _describe(policy)
        raise ValueError(
            f"{path}: the network of stage {stage!r} must take Box(shape=({n_obs},)) and output "
            f"MultiDiscrete({nvec}), but this model takes {got_obs} and outputs {got_action}"
        )
    return policy, path


def _load_file(folder: str | os.PathLike, stage: str, name: str, what: str) -> tuple[NumpyPolicy, Path]:
    """``<folder>/<stage>/<name>.npz`` or ``.zip`` as a :class:`NumpyPolicy` (see :func:`load_network`), loaded once
    per file and process; ``what`` names the network in messages."""
    base = Path(folder) / stage
    zip_file, npz_file = base / f"{name}.zip", base / f"{name}.npz"
    # the shipped folder is only written by export-pretrained (both files together), and a git checkout
    # does not keep modification times: there the export is always the one to use
    shipped = Path(folder).resolve() == pretrained_folder().resolve()
    use_npz = npz_file.is_file() and (
        shipped or not zip_file.is_file() or npz_file.stat().st_mtime >= zip_file.stat().st_mtime
    )
    if use_npz:
        path = npz_file
    elif zip_file.is_file():
        path = zip_file
    else:
        raise FileNotFoundError(
            f"maneuver policy file {zip_file} not found (nor {npz_file.name} beside it): {what} "
            f"of stage {stage!r} is expected there"
        )
    stat = path.stat()
    cache_key = (str(path.resolve()), stat.st_mtime_ns, stat.st_size)
    policy = _LOADED_NETWORKS.get(cache_key)
    if policy is None:
        try:
            policy = NumpyPolicy.load_npz(path) if use_npz else NumpyPolicy.from_zip(path)
        except (ValueError, KeyError, OSError) as error:
            raise ValueError(f"cannot load {what} of stage {stage!r} from {path}: {error}") from error
        _LOADED_NETWORKS[cache_key] = policy
    return policy, path


#: networks loaded in this process, by (file, modification time, size): every load of a file gives one object, so
#: that policies loaded apart batch together (:class:`ManeuverNetworks.batch_key`); a rewritten file is reloaded
_LOADED_NETWORKS: dict[tuple[str, int, int], NumpyPolicy] = {}


def load_stage_networks(folder: str | os.PathLike, stage: str) -> ManeuverNetworks:
    """A stage's two networks from a run folder (see :func:`load_network`).

    :param folder: the run folder
    :param stage: a key of :data:`NETWORK_SUBSETS` learned as a pair
    :return: its :class:`ManeuverNetworks`, with the files they came from
    :raises FileNotFoundError: naming the missing file
    """
    loaded = {role: load_network(folder, stage, role) for role in ROLES}
    return ManeuverNetworks(loaded["lateral"][0], loaded["longitudinal"][0], {role: loaded[role][1] for role in ROLES})


def load_maneuver_policies(folder: str | os.PathLike | None = None) -> dict[str, ManeuverNetworks]:
    """All four maneuver stages' networks, the options env's config ``maneuver_policies``.

    :param folder: a run folder with the sub-folders of :data:`MANEUVER_STAGES`; ``None``: the shipped policies
        (:func:`pretrained_folder`)
    :return: stage -> :class:`ManeuverNetworks`
    :raises FileNotFoundError: naming the missing folder or file (for the shipped policies, how to get others)
    """
    source = pretrained_folder() if folder is None else Path(folder)
    if folder is None and not all((source / stage).is_dir() for stage in MANEUVER_STAGES):
        raise FileNotFoundError(
            f"no shipped maneuver policies in {source} (expected sub-folders {list(MANEUVER_STAGES)}): train them "
            "with `make train-all` or `hrl-highway train STAGE` and load the run folder's "
            "(load_maneuver_policies('runs')), or use the stand-ins "
            "hrl_highway.envs.controllers.stand_in_policies()"
        )
    if not source.is_dir():
        raise FileNotFoundError(
            f"maneuver policy folder {source} not found (expected sub-folders {list(MANEUVER_STAGES)})"
        )
    for stage in MANEUVER_STAGES:
        if not (source / stage).is_dir():
            raise FileNotFoundError(
                f"maneuver policy folder {source / stage} not found: stage {stage!r} needs lateral.zip and "
                f"longitudinal.zip there"
            )
    return {stage: load_stage_networks(source, stage) for stage in MANEUVER_STAGES}


def load_handover_policy(stage: str, folder: str | os.PathLike | None = None) -> ManeuverNetworks:
    """The driving-in-lane networks a lane change hands over to, its env's config ``handover_policy``.

    :param stage: the lane change, a stage with a :attr:`~hrl_highway.envs.registry.Stage.handover`
    :param folder: a run folder with the hand-over's sub-folder (``lane_keeping_<lane>/``); ``None``: the shipped
        policies (:func:`pretrained_folder`)
    :return: the hand-over stage's :class:`ManeuverNetworks`
    :raises ValueError: for a stage that hands over to none
    :raises FileNotFoundError: naming the missing file
    """
    handover = registry.STAGES[stage].handover
    if handover is None:
        raise ValueError(f"stage {stage!r} hands over to no stage: only a lane change has a handover_policy")
    return load_stage_networks(pretrained_folder() if folder is None else folder, handover)


def pretrained_folder() -> Path:
    """The shipped policies' folder inside the installed package, ``hrl_highway/pretrained``."""
    return Path(str(resources.files("hrl_highway") / "pretrained"))
