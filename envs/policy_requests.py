"""Frozen-policy requests: one implementation of an env step, driven one env at a time or many envs in lockstep.

A lane change's hand-over (200 steps of the new lane's driving-in-lane networks inside one env step) and a
master decision's option (about 40 steps of a maneuver's networks) call frozen networks at every 40 Hz step.
The envs write those steps as generators (:meth:`~hrl_highway.envs.lane_change.LaneChangeEnv.step_requests`,
:meth:`~hrl_highway.envs.maneuver_selection.ManeuverSelectionEnv.step_requests`) that *yield* a
:class:`PolicyRequest` (the policy and its observation) wherever a network must choose an action, receive the
action back, and *return* the step's ``(observation, reward, terminated, truncated, info)``:

- :func:`drive` answers the requests of one generator by calling the policy: the env's own ``step``;
- :func:`drive_lockstep` advances the generators of many envs together and answers, at each round, the
  requests of every env that asks the same networks (:class:`BatchablePolicy`, e.g. the envs of one worker
  that hand over to the same driving-in-lane networks) with one batched forward pass; other policies
  (stand-in controllers) are called one observation at a time.

The physics is the env's own in both cases; a batched answer equals the single answers row by row
(:class:`~hrl_highway.agents.numpy_policy.NumpyPolicy` accumulates its products in float64 and rounds each layer
to float32, whatever BLAS kernel the batch's size selects), so an env gives the same trajectory driven either way.
"""

from __future__ import annotations

from collections.abc import Callable, Generator, Hashable, Mapping, Sequence
from typing import Any, NamedTuple, Protocol

import numpy as np

Observation = dict[str, np.ndarray]


class PolicyRequest(NamedTuple):
    """A frozen policy's action asked for by an env step.

    :param policy: callable from ``observation`` to an action (a :class:`BatchablePolicy` can be batched)
    :param observation: the policy's observation (a dict of arrays, ``"lateral"`` and ``"longitudinal"``)
    """

    policy: Callable[[Observation], Any]
    observation: Observation


#: an env step written as a generator of requests (each answered with the action), returning the step's result
StepRequests = Generator[PolicyRequest, Any, Any]


class BatchablePolicy(Protocol):
    """A policy whose actions for many observations come from one forward pass (recognised by its ``batch_key``)."""

    @property
    def batch_key(self) -> Hashable:
        """Equal for policies that compute the same function (requests with equal keys are batched together)."""

    def predict_batch(self, observations: Sequence[Observation]) -> np.ndarray:
        """The actions for ``observations``, row ``i`` equal to ``policy(observations[i])``."""


def drive(requests: StepRequests) -> Any:
    """Run a generator of requests to its end, answering each by calling its policy.

    :param requests: the generator (e.g. ``env.step_requests(action)``)
    :return: the generator's return value
    """
    try:
        request = next(requests)
        while True:
            request = requests.send(request.policy(request.observation))
    except StopIteration as stop:
        return stop.value


def drive_lockstep(generators: Mapping[Any, StepRequests]) -> dict[Any, Any]:
    """Run many generators of requests together, one request of each per round, batching equal policies.

    At each round, the pending requests whose policies are :class:`BatchablePolicy` with equal ``batch_key``
    are answered by one ``predict_batch`` (a single one by calling the policy, which answers alike); any other
    policy is called on its observation alone. A generator
    that returns leaves the rounds; the others continue until all have returned.

    :param generators: key (e.g. the env's index) -> generator
    :return: key -> the generator's return value
    """
    results: dict[Any, Any] = {}
    pending: dict[Any, PolicyRequest] = {}
    for key, generator in generators.items():
        try:
            pending[key] = next(generator)
        except StopIteration as stop:
            results[key] = stop.value
    while pending:
        answers: dict[Any, Any] = {}
        groups: dict[Hashable, list[Any]] = {}
        for key, request in pending.items():
            batch_key = getattr(request.policy, "batch_key", None)  # a BatchablePolicy (isinstance of a Protocol is slow)
            if batch_key is not None:
                groups.setdefault(batch_key, []).append(key)
            else:
                answers[key] = request.policy(request.observation)
        for keys in groups.values():
            policy = pending[keys[0]].policy
            if len(keys) == 1:  # the same answer as a batch of one, without stacking it
                answers[keys[0]] = policy(pending[keys[0]].observation)
                continue
            actions = policy.predict_batch([pending[key].observation for key in keys])
            for key, action in zip(keys, actions, strict=True):
                answers[key] = action
        following: dict[Any, PolicyRequest] = {}
        for key in pending:
            try:
                following[key] = generators[key].send(answers[key])
            except StopIteration as stop:
                results[key] = stop.value
        pending = following
    return results
