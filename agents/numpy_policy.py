"""
Torch-free inference of frozen SB3 on-policy actors.

The frozen maneuver networks run inside env workers (subprocesses) at 40 Hz. Calling
``model.predict`` there costs a torch dispatch per layer and requires torch in every worker;
:class:`NumpyPolicy` instead evaluates the actor (``mlp_extractor.policy_net`` + ``action_net``)
with plain numpy and returns the deterministic action, identical to
``model.predict(obs, deterministic=True)``.

Recommended use in env workers:

* export once, in the training process: ``NumpyPolicy.from_model(model).save_npz("lane_change.npz")``
  (or ``NumpyPolicy.from_zip("lane_change.zip").save_npz(...)``);
* in the worker, ``NumpyPolicy.load_npz("lane_change.npz")`` at construction: this never imports torch;
* if only the SB3 ``.zip`` is at hand, call :meth:`NumpyPolicy.from_zip` once at construction
  (it imports torch to read ``policy.pth``, a torch-serialised state dict), never per step:
  :meth:`predict` itself never touches torch.

Supported: ``MlpPolicy`` of A2C / PPO / MaskableA2C / MaskablePPO (``ActorCriticPolicy`` or
``MaskableActorCriticPolicy`` with the default ``FlattenExtractor``), Tanh / ReLU / ELU activations,
``Discrete`` and ``MultiDiscrete`` action spaces, float ``Box`` observations (SB3 applies no preprocessing
to those besides a cast to float32). Observation normalisation done by a ``VecNormalize`` wrapper is not
part of the policy and must be applied by the caller.

``hrl-highway bench-inference`` compares its timing with ``model.predict``.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:  # pragma: no cover - typing only, keeps this module torch-free at import time
    from stable_baselines3.common.base_class import BaseAlgorithm
    from stable_baselines3.common.policies import BasePolicy

#: Version of the ``.npz`` layout written by :meth:`NumpyPolicy.save_npz`: 1, or 2 for a network with saturated
#: inputs (``saturated_inputs`` and ``saturation`` arrays), which a reader of version 1 must not run without them.
NPZ_FORMAT_VERSION = 1
NPZ_SATURATED_FORMAT_VERSION = 2
#: The features extractors :class:`NumpyPolicy` evaluates: SB3's ``FlattenExtractor``, and the learners'
#: :class:`~hrl_highway.agents.saturated_inputs.SaturatedInputs` (recognised by name: that class is torch code of the
#: learners' layer, this module is not)
SATURATED_EXTRACTOR = "SaturatedInputs"

#: Activation names understood by :class:`NumpyPolicy`, keyed by the torch module class name.
TORCH_ACTIVATIONS = {"Tanh": "tanh", "ReLU": "relu", "ELU": "elu"}


class NumpyPolicy:
    """
    Deterministic numpy forward pass of the actor of an SB3 actor-critic ``MlpPolicy``.

    The network is ``obs -> [Linear -> activation] * k -> Linear (action_net) -> logits``;
    the action is the argmax of the logits (per sub-space for ``MultiDiscrete``), which is what
    SB3's ``CategoricalDistribution.mode()`` / ``MultiCategoricalDistribution.mode()`` return.

    :param weights: Weight matrices in torch layout ``(out_features, in_features)``, hidden layers first,
        ``action_net`` last
    :param biases: Bias vectors, one per weight matrix
    :param activation: ``"tanh"``, ``"relu"`` or ``"elu"``, applied after every layer but the last
    :param nvec: Number of actions of each sub-space (``[n]`` for ``Discrete(n)``)
    :param obs_shape: Shape of one observation (flattened before the first layer, as ``FlattenExtractor``)
    :param discrete: True for a ``Discrete`` action space (scalar actions), False for ``MultiDiscrete``
    :param elu_alpha: ``alpha`` of the ELU activation
    :param dtype: Floating point type of the computation; ``np.float32`` (default) matches torch
    :param saturated_inputs: positions of the flattened observation that enter the first layer as
        ``saturation * tanh(x / saturation)`` (the ``SaturatedInputs`` features extractor); none by default
    :param saturation: the bound of the saturated inputs
    """

    def __init__(
        self,
        weights: Sequence[np.ndarray],
        biases: Sequence[np.ndarray],
        activation: str,
        nvec: Sequence[int],
        obs_shape: Sequence[int],
        discrete: bool,
        elu_alpha: float = 1.0,
        dtype: type[np.floating] | np.dtype = np.float32,
        saturated_inputs: Sequence[int] = (),
        saturation: float = 4.0,
    ) -> None:
        if activation not in TORCH_ACTIVATIONS.values():
            raise ValueError(
                f"Unsupported activation {activation!r}, expected one of {sorted(TORCH_ACTIVATIONS.values())}"
            )
        if len(weights) == 0 or len(weights) != len(biases):
            raise ValueError(
                f"Expected as many weights as biases (at least one), got {len(weights)} and {len(biases)}"
            )
        self.dtype = np.dtype(dtype)
        self.activation = activation
        self.elu_alpha = float(elu_alpha)
        self.nvec = np.asarray(nvec, dtype=np.int64).reshape(-1)
        self.obs_shape = tuple(int(d) for d in obs_shape)
        self.discrete = bool(discrete)
        if self.discrete and self.nvec.size != 1:
            raise ValueError(f"A Discrete action space has a single sub-space, got nvec={self.nvec}")
        # Weights are kept transposed, (in, out), so that a forward pass is `x @ w + b` for (b, in) inputs
        self._weights_t = [np.ascontiguousarray(np.asarray(w, dtype=self.dtype).T) for w in weights]
        self._biases = [np.asarray(b, dtype=self.dtype).reshape(-1) for b in biases]
        # the weights the products are accumulated with (float64 for a float32 computation, see _forward)
        self._products = [_accumulation_weights(w) for w in self._weights_t]
        n_in = int(np.prod(self.obs_shape))
        for i, (w, b) in enumerate(zip(self._weights_t, self._biases, strict=True)):
            if w.shape[0] != n_in or b.shape != (w.shape[1],):
                raise ValueError(
                    f"Layer {i}: weight {w.T.shape} / bias {b.shape} do not chain with input size {n_in}"
                )
            n_in = w.shape[1]
        if n_in != int(self.nvec.sum()):
            raise ValueError(
                f"The last layer has {n_in} outputs but the action space needs {int(self.nvec.sum())} logits"
            )
        self.saturated_inputs = np.asarray(saturated_inputs, dtype=np.int64).reshape(-1)
        self.saturation = float(saturation)
        n_obs = int(np.prod(self.obs_shape))
        if self.saturated_inputs.size and (self.saturated_inputs.min() < 0 or self.saturated_inputs.max() >= n_obs):
            raise ValueError(f"saturated inputs {self.saturated_inputs.tolist()} outside an observation of {n_obs}")
        if not self.saturation > 0:
            raise ValueError(f"saturation must be > 0, got {self.saturation}")
        # consecutive saturated inputs (the usual case: one gap, or neighbours) as a slice, which selects them without
        # a fancy-index copy and write-back
        first = int(self.saturated_inputs[0]) if self.saturated_inputs.size else 0
        consecutive = np.array_equal(self.saturated_inputs, np.arange(first, first + self.saturated_inputs.size))
        self._saturated_slice = slice(first, first + self.saturated_inputs.size) if consecutive else None
        ends = np.cumsum(self.nvec)
        self._sub_slices = [slice(int(e - n), int(e)) for e, n in zip(ends, self.nvec, strict=True)]
        self._equal_sub_spaces = bool(np.all(self.nvec == self.nvec[0]))

    # ------------------------------------------------------------------ construction

    @classmethod
    def from_model(
        cls, model: BaseAlgorithm | BasePolicy, dtype: type[np.floating] | np.dtype = np.float32
    ) -> NumpyPolicy:
        """
        Extract the actor of an in-memory SB3 model (or of its policy).

        :param model: An A2C / PPO / MaskableA2C / MaskablePPO model, or its ``policy``
        :param dtype: Floating point type of the numpy computation
        :return: The numpy policy
        """
        from stable_baselines3.common.torch_layers import FlattenExtractor
        from torch import nn

        policy = getattr(model, "policy", model)
        extractor = policy.pi_features_extractor
        if type(extractor).__name__ == SATURATED_EXTRACTOR:
            saturated = {"saturated_inputs": list(extractor.saturated_inputs), "saturation": extractor.saturation}
        elif type(extractor) is FlattenExtractor:
            saturated = {}
        else:
            raise ValueError(f"Only the default FlattenExtractor and {SATURATED_EXTRACTOR} are supported, got "
                             f"{type(extractor).__name__}")
        _check_spaces(policy.observation_space, policy.action_space)
        weights, biases, activations = [], [], []
        for layer in policy.mlp_extractor.policy_net:
            if isinstance(layer, nn.Linear):
                weights.append(layer.weight.detach().cpu().numpy())
                biases.append(layer.bias.detach().cpu().numpy())
            elif type(layer).__name__ in TORCH_ACTIVATIONS:
                activations.append(layer)
            else:
                raise ValueError(f"Unsupported layer {layer!r} in mlp_extractor.policy_net")
        names = {type(layer).__name__ for layer in activations}
        if len(names) > 1:
            raise ValueError(f"Mixed activations are not supported: {sorted(names)}")
        # Without hidden layers there is no activation module: use the policy's declared one (unused anyway)
        activation_name = names.pop() if names else policy.activation_fn.__name__
        alphas = {float(layer.alpha) for layer in activations if isinstance(layer, nn.ELU)}
        if len(alphas) > 1:
            raise ValueError(f"ELU layers with different alphas are not supported: {sorted(alphas)}")
        if not isinstance(policy.action_net, nn.Linear):
            raise ValueError(f"action_net must be a Linear layer, got {policy.action_net!r}")
        weights.append(policy.action_net.weight.detach().cpu().numpy())
        biases.append(policy.action_net.bias.detach().cpu().numpy())
        return cls._from_spaces(
            weights,
            biases,
            activation_name,
            policy.observation_space,
            policy.action_space,
            alphas.pop() if alphas else 1.0,
            dtype,
            **saturated,
        )

    @classmethod
    def from_zip(
        cls, path: str | os.PathLike, dtype: type[np.floating] | np.dtype = np.float32
    ) -> NumpyPolicy:
        """
        Extract the actor from an SB3 ``.zip`` saved by ``model.save()`` (any on-policy algorithm class).

        ``policy.pth`` inside the archive is a torch-serialised state dict, so this imports torch
        (inside the function). Call it once, e.g. at env-worker construction, or better export with
        :meth:`save_npz` and use :meth:`load_npz`, which never imports torch.

        :param path: Path to the ``.zip`` archive
        :param dtype: Floating point type of the numpy computation
        :return: The numpy policy
        """
        from stable_baselines3.common.save_util import load_from_zip_file
        from stable_baselines3.common.torch_layers import FlattenExtractor

        data, params, _ = load_from_zip_file(path, device="cpu")
        assert data is not None
        policy_kwargs: dict[str, Any] = data.get("policy_kwargs", {}) or {}
        extractor = policy_kwargs.get("features_extractor_class", FlattenExtractor)
        if getattr(extractor, "__name__", None) == SATURATED_EXTRACTOR:
            arguments = policy_kwargs.get("features_extractor_kwargs") or {}
            saturated = {"saturated_inputs": list(arguments["saturated_inputs"]),
                         "saturation": float(arguments.get("saturation", 4.0))}
        elif extractor is FlattenExtractor:
            saturated = {}
        else:
            raise ValueError(f"Only the default FlattenExtractor and {SATURATED_EXTRACTOR} are supported, got "
                             f"{getattr(extractor, '__name__', extractor)}")
        state = params["policy"]
        # ActorCriticPolicy's default activation_fn, used by A2C / PPO unless policy_kwargs override it
        activation_fn = policy_kwargs.get("activation_fn")
        activation_name = "Tanh" if activation_fn is None else activation_fn.__name__
        prefix = "mlp_extractor.policy_net."
        indices = sorted({int(k[len(prefix) :].split(".")[0]) for k in state if k.startswith(prefix)})
        weights = [state[f"{prefix}{i}.weight"].cpu().numpy() for i in indices]
        biases = [state[f"{prefix}{i}.bias"].cpu().numpy() for i in indices]
        weights.append(state["action_net.weight"].cpu().numpy())
        biases.append(state["action_net.bias"].cpu().numpy())
        return cls._from_spaces(
            weights, biases, activation_name, data["observation_space"], data["action_space"], 1.0, dtype, **saturated
        )

    @classmethod
    def _from_spaces(
        cls,
        weights: list[np.ndarray],
        biases: list[np.ndarray],
        torch_activation: str,
        observation_space: Any,
        action_space: Any,
        elu_alpha: float,
        dtype: type[np.floating] | np.dtype,
        saturated_inputs: Sequence[int] = (),
        saturation: float = 4.0,
    ) -> NumpyPolicy:
        from gymnasium import spaces

        _check_spaces(observation_space, action_space)
        if torch_activation not in TORCH_ACTIVATIONS:
            raise ValueError(
                f"Unsupported activation {torch_activation}, expected one of {sorted(TORCH_ACTIVATIONS)}"
            )
        discrete = isinstance(action_space, spaces.Discrete)
        nvec = [int(action_space.n)] if discrete else [int(n) for n in action_space.nvec]
        return cls(
            weights,
            biases,
            TORCH_ACTIVATIONS[torch_activation],
            nvec=nvec,
            obs_shape=observation_space.shape,
            discrete=discrete,
            elu_alpha=elu_alpha,
            dtype=dtype,
            saturated_inputs=saturated_inputs,
            saturation=saturation,
        )

    # ------------------------------------------------------------------ npz export

    def save_npz(self, path: str | os.PathLike, storage_dtype: type[np.floating] | np.dtype | None = None) -> None:
        """
        Save the actor as a plain numpy ``.npz`` (no pickle): ``weight_<i>`` (torch layout, out x in),
        ``bias_<i>``, ``n_layers``, ``activation``, ``elu_alpha``, ``nvec``, ``obs_shape``, ``discrete``,
        ``format_version`` (1; 2 with ``saturated_inputs`` and ``saturation`` for a network with saturated inputs).

        :param path: Destination file (numpy appends ``.npz`` if missing)
        :param storage_dtype: Floating point type of the stored weights and biases; default: the
            computation dtype (``np.float16`` halves the file and rounds each weight to it)
        """
        dtype = self.dtype if storage_dtype is None else np.dtype(storage_dtype)
        arrays: dict[str, np.ndarray] = {}
        for i, (w, b) in enumerate(zip(self._weights_t, self._biases, strict=True)):
            arrays[f"weight_{i}"] = np.ascontiguousarray(w.T, dtype=dtype)
            arrays[f"bias_{i}"] = b.astype(dtype)
        if self.saturated_inputs.size:
            arrays["saturated_inputs"] = self.saturated_inputs
            arrays["saturation"] = np.array(self.saturation)
        np.savez(
            path,
            format_version=np.array(NPZ_SATURATED_FORMAT_VERSION if self.saturated_inputs.size else NPZ_FORMAT_VERSION),
            n_layers=np.array(len(self._weights_t)),
            activation=np.array(self.activation),
            elu_alpha=np.array(self.elu_alpha),
            nvec=self.nvec,
            obs_shape=np.array(self.obs_shape, dtype=np.int64),
            discrete=np.array(self.discrete),
            **arrays,
        )

    @classmethod
    def load_npz(
        cls, path: str | os.PathLike, dtype: type[np.floating] | np.dtype | None = None
    ) -> NumpyPolicy:
        """
        Load a policy written by :meth:`save_npz`. Never imports torch.

        :param path: The ``.npz`` file
        :param dtype: Floating point type of the computation; default: the dtype of the stored weights, but
            float32 for weights stored in half precision
        :return: The numpy policy
        :raises FileNotFoundError: if there is no such file
        :raises ValueError: naming the file, if it is not a readable NumpyPolicy export (truncated, corrupt,
            another kind of file, missing or inconsistent arrays, unsupported format version)
        """

        def unreadable(reason: str | BaseException) -> ValueError:
            if isinstance(reason, BaseException):
                reason = f"{type(reason).__name__}: {reason}" if str(reason) else type(reason).__name__
            return ValueError(f"{os.fspath(path)}: not a readable NumpyPolicy export ({reason})")

        # Any error while reading means a damaged or foreign file: zipfile.BadZipFile, EOFError, zlib.error,
        # KeyError, NotImplementedError (an unknown compression), ValueError (pickled data), OSError, ...
        try:
            loaded = np.load(path, allow_pickle=False)
        except FileNotFoundError:
            raise
        except Exception as error:
            raise unreadable(error) from None
        if not isinstance(loaded, np.lib.npyio.NpzFile):
            raise unreadable("a single .npy array, not an .npz archive")
        try:
            with loaded as f:
                arrays = {name: f[name] for name in f.files}  # reads (and CRC-checks) every member here
        except Exception as error:
            raise unreadable(error) from None
        try:
            version = int(arrays["format_version"])
        except KeyError:
            raise unreadable("no array 'format_version'") from None
        except (TypeError, ValueError) as error:
            raise unreadable(f"format_version: {error}") from None
        if version not in (NPZ_FORMAT_VERSION, NPZ_SATURATED_FORMAT_VERSION):
            raise unreadable(f"format version {version}, supported: {NPZ_FORMAT_VERSION}, {NPZ_SATURATED_FORMAT_VERSION}")
        try:
            n_layers = int(arrays["n_layers"])
            weights = [arrays[f"weight_{i}"] for i in range(n_layers)]
            biases = [arrays[f"bias_{i}"] for i in range(n_layers)]
            fields = dict(
                activation=str(arrays["activation"]),
                nvec=arrays["nvec"].tolist(),
                obs_shape=arrays["obs_shape"].tolist(),
                discrete=bool(arrays["discrete"]),
                elu_alpha=float(arrays["elu_alpha"]),
            )
            if version == NPZ_SATURATED_FORMAT_VERSION:
                fields["saturated_inputs"] = arrays["saturated_inputs"].tolist()
                fields["saturation"] = float(arrays["saturation"])
        except KeyError as error:
            raise unreadable(f"no array {error.args[0]!r}") from None
        except (TypeError, ValueError) as error:
            raise unreadable(error) from None
        try:
            return cls(
                weights,
                biases,
                dtype=np.result_type(weights[0].dtype, np.float32) if dtype is None else dtype,
                **fields,
            )
        except (TypeError, ValueError, IndexError) as error:  # arrays that do not form a network
            raise unreadable(error) from None

    # ------------------------------------------------------------------ inference

    def logits(self, obs: np.ndarray) -> np.ndarray:
        """
        Unnormalised action logits (``action_net`` output).

        :param obs: One observation of shape ``obs_shape`` or a batch ``(b, *obs_shape)``
        :return: ``(sum(nvec),)`` for a single observation, ``(b, sum(nvec))`` for a batch
        """
        x, single = self._as_batch(obs)
        logits = self._forward(x)
        return logits[0] if single else logits

    def predict(self, obs: np.ndarray, action_masks: np.ndarray | None = None) -> np.ndarray:
        """
        Deterministic action, as ``model.predict(obs, deterministic=True)[0]``.

        :param obs: One observation of shape ``obs_shape`` or a batch ``(b, *obs_shape)``
        :param action_masks: Optional boolean masks (True = allowed), shape ``(sum(nvec),)`` or
            ``(b, sum(nvec))``; masked logits are set to ``-inf`` before the argmax
            (as sb3-contrib's ``MaskableCategorical``)
        :return: Discrete: ``()`` for one observation, ``(b,)`` for a batch;
            MultiDiscrete: ``(len(nvec),)`` / ``(b, len(nvec))``; dtype int64
        :raises ValueError: on a shape mismatch or a mask allowing no action in some sub-space
        """
        x, single = self._as_batch(obs)
        logits = self._forward(x)
        if action_masks is not None:
            masks = np.asarray(action_masks, dtype=bool)
            if masks.size != logits.size:
                raise ValueError(
                    f"Action masks of shape {masks.shape} do not match {logits.shape[0]} x {logits.shape[1]} logits"
                )
            masks = masks.reshape(logits.shape)
            for j, sub in enumerate(self._sub_slices):
                empty = np.flatnonzero(~masks[:, sub].any(axis=1))
                if empty.size > 0:
                    raise ValueError(
                        f"Action mask allows no action for batch index {int(empty[0])}, sub-action {j}"
                    )
            logits = np.where(masks, logits, -np.inf)
        if self._equal_sub_spaces:
            # Fast path (Discrete, or MultiDiscrete with equal sizes): one argmax over a (b, k, n) view
            actions = logits.reshape(logits.shape[0], self.nvec.size, int(self.nvec[0])).argmax(axis=2)
        else:
            actions = np.stack([logits[:, sub].argmax(axis=1) for sub in self._sub_slices], axis=1)
        actions = actions.astype(np.int64, copy=False)
        if self.discrete:
            actions = actions[:, 0]
        return actions[0] if single else actions

    __call__ = predict

    def _as_batch(self, obs: np.ndarray) -> tuple[np.ndarray, bool]:
        obs = np.asarray(obs)
        if obs.shape == self.obs_shape:
            return self._saturate(obs.reshape(1, -1).astype(self.dtype, copy=False)), True
        if obs.ndim == len(self.obs_shape) + 1 and obs.shape[1:] == self.obs_shape:
            return self._saturate(obs.reshape(obs.shape[0], -1).astype(self.dtype, copy=False)), False
        raise ValueError(
            f"Observation of shape {obs.shape} does not match {self.obs_shape} or (batch, *{self.obs_shape})"
        )

    def _saturate(self, x: np.ndarray, copy: bool = True) -> np.ndarray:
        """The flattened batch ``x`` with the saturated inputs bounded, ``saturation * tanh(x / saturation)`` in the
        computation's dtype, as the ``SaturatedInputs`` extractor computes it (a copy unless ``copy`` is False)."""
        if not self.saturated_inputs.size:
            return x
        if copy:
            x = x.copy()
        bound = self.dtype.type(self.saturation)
        if self._saturated_slice is not None:
            inputs = x[:, self._saturated_slice]  # a view of x
            inputs[...] = bound * np.tanh(inputs / bound)
            return x
        x[:, self.saturated_inputs] = bound * np.tanh(x[:, self.saturated_inputs] / bound)
        return x

    def _forward(self, x: np.ndarray) -> np.ndarray:
        """Logits of a flattened batch ``(b, prod(obs_shape))``.

        Each row's logits are the same whatever the batch it comes in, so that envs batched over a worker act
        exactly as one env alone (:mod:`hrl_highway.envs.policy_requests`). BLAS does not give that by itself:
        its kernels depend on the number of rows (a matrix-vector kernel for one row; OpenBLAS's small-matrix
        kernels, on some CPUs, up to a few dozen rows), and each kernel sums the products in its own order. So
        a float32 computation accumulates its products in float64 and rounds each layer's result to float32
        (:func:`_accumulated_product`): the kernels' float64 sums differ by a few float64 units, far below
        float32's resolution, and round to the same float32. That holds for the matrix-vector kernel of a single
        row too: the shipped networks gave the same logits for 160,000 random observations multiplied alone and as
        two copies of themselves, and one row alone costs a quarter of two (OpenBLAS packs the whole weight matrix
        for a matrix-matrix product; 16 against 60 us for a 256 x 256 layer on the 2-core machine).
        """
        last = len(self._weights_t) - 1
        for i, (w, b) in enumerate(zip(self._products, self._biases, strict=True)):
            x = _accumulated_product(x, w, self.dtype)
            x += b
            if i < last:
                x = self._activate(x)
        return x

    def _activate(self, x: np.ndarray) -> np.ndarray:
        return _activate(x, self.activation, self.elu_alpha)

    def __repr__(self) -> str:
        sizes = [w.shape[0] for w in self._weights_t] + [self._weights_t[-1].shape[1]]
        space = f"Discrete({self.nvec[0]})" if self.discrete else f"MultiDiscrete({self.nvec.tolist()})"
        saturated = (f", saturated_inputs={self.saturated_inputs.tolist()} (bound {self.saturation})"
                     if self.saturated_inputs.size else "")
        return (f"NumpyPolicy(layers={sizes}, activation={self.activation!r}, actions={space}, dtype={self.dtype}"
                f"{saturated})")


def _accumulation_weights(w: np.ndarray) -> np.ndarray:
    """The weights a product with ``w`` is accumulated with: float64 for float32 weights (see
    :meth:`NumpyPolicy._forward`), ``w`` itself otherwise."""
    return w.astype(np.float64) if w.dtype == np.float32 else w


def _accumulated_product(x: np.ndarray, w: np.ndarray, dtype: np.dtype) -> np.ndarray:
    """``x @ w`` in ``w``'s precision (float32 inputs are exact in float64), rounded to ``dtype``."""
    return np.matmul(x, w).astype(dtype, copy=False)


def _activate(x: np.ndarray, activation: str, elu_alpha: float) -> np.ndarray:
    """Apply ``activation`` to ``x`` in place and return it."""
    if activation == "tanh":
        return np.tanh(x, out=x)
    if activation == "relu":
        return np.maximum(x, 0, out=x)
    # ELU(x) = x if x > 0 else alpha * expm1(x), computed as max(x, 0) + alpha * expm1(min(x, 0)):
    # bit-identical on each branch (one of the two terms is exactly 0) and no overflow in expm1
    neg = np.minimum(x, 0)
    np.expm1(neg, out=neg)
    if elu_alpha != 1.0:
        neg *= elu_alpha
    np.maximum(x, 0, out=x)
    x += neg
    return x


class StackedPolicies:
    """
    Several :class:`NumpyPolicy` actors of one shape evaluated together: each layer is one stacked matrix product
    (``np.matmul`` of ``(k, b, in) @ (k, in, out)``) for the ``k`` networks and the ``b`` observations, instead of one
    product per network. The networks must have the same hidden sizes, activation, action space and dtype; their
    inputs may differ in size (the first layer's weights are padded with zero rows, and so are the inputs).

    As in :meth:`NumpyPolicy._forward`, the products are accumulated in float64, so that a row's actions are the
    same whatever the batch it comes in, one row alone included.

    :param policies: the networks
    :raises ValueError: naming what differs if the networks cannot be stacked (see :meth:`incompatibility`)
    """

    def __init__(self, policies: Sequence[NumpyPolicy]) -> None:
        reason = self.incompatibility(policies)
        if reason:
            raise ValueError(f"cannot stack these networks: {reason}")
        first = policies[0]
        self.policies = list(policies)
        self.dtype = first.dtype
        self.activation, self.elu_alpha = first.activation, first.elu_alpha
        self.n_inputs = [int(np.prod(p.obs_shape)) for p in policies]
        width = max(self.n_inputs)
        first_layer = np.zeros((len(policies), width, first._weights_t[0].shape[1]), dtype=self.dtype)
        for i, p in enumerate(policies):
            first_layer[i, : self.n_inputs[i]] = p._weights_t[0]
        self._weights = [_accumulation_weights(first_layer)] + [
            np.stack([p._products[j] for p in policies]) for j in range(1, len(first._weights_t))
        ]
        self._biases = [np.stack([p._biases[j] for p in policies])[:, None, :] for j in range(len(first._biases))]
        self._width = width
        self._n_actions = int(first.nvec[0])

    @staticmethod
    def incompatibility(policies: Sequence[NumpyPolicy]) -> str:
        """Why ``policies`` cannot be stacked ("" if they can): they must be at least one, all ``Discrete`` with
        the same number of actions, with the same hidden sizes, activation and dtype."""
        if not policies:
            return "no networks"
        first = policies[0]
        for p in policies:
            if not p.discrete or p.nvec.tolist() != first.nvec.tolist():
                return f"action spaces differ or are not Discrete: {first.nvec.tolist()} and {p.nvec.tolist()}"
            if [w.shape[1] for w in p._weights_t] != [w.shape[1] for w in first._weights_t]:
                return "layer sizes differ"
            if (p.activation, p.elu_alpha, p.dtype) != (first.activation, first.elu_alpha, first.dtype):
                return "activations or dtypes differ"
        return ""

    def predict(self, observations: Sequence[np.ndarray]) -> np.ndarray:
        """
        Deterministic actions of every network for its batch of observations.

        :param observations: one ``(b, *obs_shape)`` batch per network (the same ``b`` for all)
        :return: ``(number of networks, b)`` int64 actions, row ``i`` equal to ``policies[i].predict(observations[i])``
            computed alone up to the rounding of the stacked product
        """
        batch = len(observations[0])
        x = np.zeros((len(self.policies), batch, self._width), dtype=self.dtype)
        for i, obs in enumerate(observations):
            inputs = x[i, :, : self.n_inputs[i]]  # a view: filled and saturated in place
            inputs[...] = np.asarray(obs).reshape(batch, -1)
            self.policies[i]._saturate(inputs, copy=False)
        last = len(self._weights) - 1
        for j, (w, b) in enumerate(zip(self._weights, self._biases, strict=True)):
            x = _accumulated_product(x, w, self.dtype)
            x += b
            if j < last:
                x = _activate(x, self.activation, self.elu_alpha)
        return x.argmax(axis=2).astype(np.int64, copy=False)


def _check_spaces(observation_space: Any, action_space: Any) -> None:
    from gymnasium import spaces

    if not isinstance(observation_space, spaces.Box) or not np.issubdtype(
        observation_space.dtype, np.floating
    ):
        raise ValueError(
            f"Only float Box observation spaces are supported (no preprocessing), got {observation_space}"
        )
    if not isinstance(action_space, (spaces.Discrete, spaces.MultiDiscrete)):
        raise ValueError(f"Only Discrete and MultiDiscrete action spaces are supported, got {action_space}")
    if isinstance(action_space, spaces.Discrete) and int(action_space.start) != 0:
        raise ValueError(f"Discrete action spaces with start != 0 are not supported, got {action_space}")
    if isinstance(action_space, spaces.MultiDiscrete) and (
        np.asarray(action_space.nvec).ndim != 1 or np.any(np.asarray(action_space.start) != 0)
    ):
        raise ValueError(
            f"Only one-dimensional MultiDiscrete spaces with start 0 are supported, got {action_space}"
        )
