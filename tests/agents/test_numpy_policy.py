"""Tests of :class:`hrl_highway.agents.numpy_policy.NumpyPolicy`: same actions as ``model.predict(deterministic=True)``."""

import re
import subprocess
import sys
import textwrap

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3 import A2C, PPO

from hrl_highway.agents.maskable_a2c import MaskableA2C
from hrl_highway.agents.numpy_policy import NumpyPolicy

th.set_num_threads(1)

N_OBS = 1000


class SpacesEnv(gym.Env):
    """Does nothing: only carries the spaces the model is built for."""

    def __init__(self, observation_space: spaces.Space, action_space: spaces.Space):
        self.observation_space = observation_space
        self.action_space = action_space

    def reset(self, seed=None, options=None):
        super().reset(seed=seed)
        return self.observation_space.sample(), {}

    def step(self, action):
        return self.observation_space.sample(), 0.0, True, False, {}

    def action_masks(self) -> np.ndarray:
        n = (
            self.action_space.n
            if isinstance(self.action_space, spaces.Discrete)
            else int(self.action_space.nvec.sum())
        )
        return np.ones(n, bool)


def make_model(algo=A2C, action_space=None, activation=th.nn.ELU, net_arch=(64, 64), obs_shape=(17,), seed=0):
    action_space = spaces.MultiDiscrete([9, 9]) if action_space is None else action_space
    env = SpacesEnv(spaces.Box(-np.inf, np.inf, obs_shape, np.float32), action_space)
    kwargs = dict(n_steps=8, batch_size=8) if algo is PPO else {}
    model = algo(
        "MlpPolicy",
        env,
        seed=seed,
        device="cpu",
        policy_kwargs=dict(net_arch=dict(pi=list(net_arch), vf=[32]), activation_fn=activation),
        **kwargs,
    )
    # Perturb the (orthogonal, 0.01-gain) initial weights so that logits are O(1) and actions vary a lot,
    # as in a trained policy
    gen = th.Generator().manual_seed(seed)
    with th.no_grad():
        for p in model.policy.parameters():
            p.add_(0.3 * th.randn(p.shape, generator=gen))
    return model


def random_obs(n: int = N_OBS, shape=(17,), seed: int = 1) -> np.ndarray:
    return (3.0 * np.random.default_rng(seed).standard_normal((n, *shape))).astype(np.float32)


CASES = [
    pytest.param(A2C, spaces.MultiDiscrete([9, 9]), th.nn.ELU, id="a2c-multidiscrete-elu"),
    pytest.param(A2C, spaces.Discrete(7), th.nn.Tanh, id="a2c-discrete-tanh"),
    pytest.param(PPO, spaces.MultiDiscrete([3, 5, 2]), th.nn.ReLU, id="ppo-multidiscrete-unequal-relu"),
    pytest.param(PPO, spaces.Discrete(5), th.nn.ELU, id="ppo-discrete-elu"),
    pytest.param(MaskableA2C, spaces.MultiDiscrete([9, 9]), th.nn.ELU, id="maskable_a2c-multidiscrete-elu"),
    pytest.param(MaskableA2C, spaces.Discrete(9), th.nn.ReLU, id="maskable_a2c-discrete-relu"),
]


@pytest.mark.parametrize("algo, action_space, activation", CASES)
def test_same_actions_as_model_predict(algo, action_space, activation) -> None:
    model = make_model(algo, action_space, activation)
    np_policy = NumpyPolicy.from_model(model)
    obs = random_obs()
    expected, _ = model.predict(obs, deterministic=True)
    # Batched
    batched = np_policy.predict(obs)
    assert batched.shape == expected.shape and batched.dtype == np.int64
    np.testing.assert_array_equal(batched, expected)
    # Single observations, one by one (shape and value of each action as model.predict on one obs)
    for o, e in zip(obs, expected, strict=True):
        single = np_policy.predict(o)
        assert single.shape == model.predict(o, deterministic=True)[0].shape == e.shape
        np.testing.assert_array_equal(single, e)
    # The comparison is not vacuous: the policy picks many different actions
    assert len(np.unique(expected.reshape(N_OBS, -1), axis=0)) >= 4
    # Logits equal the torch ones up to float32 rounding
    with th.no_grad():
        torch_logits = model.policy.action_net(
            model.policy.mlp_extractor.forward_actor(th.as_tensor(obs))
        ).numpy()
    np.testing.assert_allclose(np_policy.logits(obs), torch_logits, rtol=1e-4, atol=1e-4)


def test_multidimensional_box_observation_is_flattened() -> None:
    model = make_model(A2C, spaces.Discrete(4), th.nn.Tanh, obs_shape=(3, 5))
    np_policy = NumpyPolicy.from_model(model)
    obs = random_obs(200, shape=(3, 5))
    np.testing.assert_array_equal(np_policy.predict(obs), model.predict(obs, deterministic=True)[0])
    assert np_policy.predict(obs[0]).shape == ()
    with pytest.raises(ValueError, match="does not match"):
        np_policy.predict(obs.reshape(200, 15))


def test_discrete_action_masks_match_maskable_predict() -> None:
    model = make_model(MaskableA2C, spaces.Discrete(9), th.nn.ELU)
    np_policy = NumpyPolicy.from_model(model)
    obs = random_obs()
    rng = np.random.default_rng(2)
    masks = rng.random((N_OBS, 9)) < 0.3
    masks[np.arange(N_OBS), rng.integers(9, size=N_OBS)] = True
    expected, _ = model.predict(obs, deterministic=True, action_masks=masks)
    actions = np_policy.predict(obs, action_masks=masks)
    np.testing.assert_array_equal(actions, expected)
    assert masks[np.arange(N_OBS), actions].all()
    assert np.any(actions != np_policy.predict(obs))  # masking changed some choices
    for i in range(20):
        assert np_policy.predict(obs[i], action_masks=masks[i]) == expected[i]
    bad = masks[:3].copy()
    bad[2] = False
    with pytest.raises(ValueError, match="no action for batch index 2"):
        np_policy.predict(obs[:3], action_masks=bad)


def test_multidiscrete_action_masks() -> None:
    model = make_model(MaskableA2C, spaces.MultiDiscrete([9, 9]), th.nn.ELU)
    np_policy = NumpyPolicy.from_model(model)
    obs = random_obs(300)
    masks = np.random.default_rng(3).random((300, 18)) < 0.5
    masks[:, 0] = masks[:, 9] = True
    expected, _ = model.predict(obs, deterministic=True, action_masks=masks)
    np.testing.assert_array_equal(np_policy.predict(obs, action_masks=masks), expected)


def test_npz_round_trip(tmp_path) -> None:
    model = make_model(A2C, spaces.MultiDiscrete([9, 9]), th.nn.ELU, net_arch=(256, 256))
    np_policy = NumpyPolicy.from_model(model)
    np_policy.save_npz(tmp_path / "policy.npz")
    loaded = NumpyPolicy.load_npz(tmp_path / "policy.npz")
    obs = random_obs()
    np.testing.assert_array_equal(loaded.logits(obs), np_policy.logits(obs))  # bit-identical
    np.testing.assert_array_equal(loaded.predict(obs), model.predict(obs, deterministic=True)[0])
    assert (loaded.activation, loaded.nvec.tolist(), loaded.obs_shape, loaded.discrete) == (
        "elu",
        [9, 9],
        (17,),
        False,
    )
    with np.load(tmp_path / "policy.npz", allow_pickle=False) as f:  # plain arrays, no pickled objects
        assert f["weight_0"].shape == (256, 17) and f["weight_2"].shape == (18, 256)
    # float64 variant: same logits up to float32 rounding
    np.testing.assert_allclose(
        NumpyPolicy.load_npz(tmp_path / "policy.npz", dtype=np.float64).logits(obs),
        np_policy.logits(obs),
        rtol=1e-4,
        atol=1e-4,
    )


def test_npz_in_half_precision_holds_the_rounded_weights_and_computes_in_float32(tmp_path) -> None:
    model = make_model(A2C, spaces.MultiDiscrete([9, 9]), th.nn.ELU, net_arch=(256, 256))
    np_policy = NumpyPolicy.from_model(model)
    np_policy.save_npz(tmp_path / "full.npz")
    np_policy.save_npz(tmp_path / "half.npz", storage_dtype=np.float16)
    assert (tmp_path / "half.npz").stat().st_size < 0.6 * (tmp_path / "full.npz").stat().st_size
    with np.load(tmp_path / "half.npz", allow_pickle=False) as f:
        assert f["weight_0"].dtype == np.float16 and f["bias_2"].dtype == np.float16
    loaded = NumpyPolicy.load_npz(tmp_path / "half.npz")
    assert loaded.dtype == np.float32
    rounded = NumpyPolicy.from_model(model.policy.half().float())  # the same rounding in torch
    obs = random_obs()
    np.testing.assert_array_equal(loaded.logits(obs), rounded.logits(obs))
    full = np_policy.logits(obs)
    assert np.abs(loaded.logits(obs) - full).max() < 1e-2 * np.abs(full).max()  # about float16's 3 digits
    assert not np.array_equal(loaded.logits(obs), full)  # rounded, not copied


def small_npz(tmp_path) -> tuple[NumpyPolicy, bytes]:
    """A torch-free policy (17 -> 64 -> 18 logits) and the bytes of its ``.npz`` export."""
    rng = np.random.default_rng(0)
    policy = NumpyPolicy(
        [rng.standard_normal((64, 17)).astype(np.float32), rng.standard_normal((18, 64)).astype(np.float32)],
        [np.zeros(64, np.float32), np.zeros(18, np.float32)],
        "elu",
        nvec=[9, 9],
        obs_shape=[17],
        discrete=False,
    )
    policy.save_npz(tmp_path / "good.npz")
    return policy, (tmp_path / "good.npz").read_bytes()


def _flip_middle(data: bytes) -> bytes:
    middle = len(data) // 2  # inside weight_0, the largest member: its CRC no longer matches
    return data[:middle] + bytes([data[middle] ^ 0xFF]) + data[middle + 1 :]


def _write_npz(path, **arrays) -> bytes:
    np.savez(path, **arrays)
    return path.read_bytes()


@pytest.mark.parametrize(
    ("damage", "reason"),
    [
        pytest.param(lambda data, tmp: b"", "EOFError", id="empty"),
        pytest.param(lambda data, tmp: data[: len(data) // 2], "BadZipFile", id="truncated"),
        pytest.param(lambda data, tmp: data[:-10], "BadZipFile", id="truncated-end"),
        pytest.param(lambda data, tmp: _flip_middle(data), "BadZipFile: Bad CRC-32", id="corrupt"),
        pytest.param(lambda data, tmp: b"not a policy at all\n" * 10, "ValueError", id="text"),
        pytest.param(lambda data, tmp: _write_npz(tmp / "x.npz", weights=np.ones(3)), "no array 'format_version'",
                     id="foreign-npz"),
        pytest.param(lambda data, tmp: _write_npz(tmp / "x.npz", format_version=np.array(1), n_layers=np.array(2)),
                     "no array 'weight_0'", id="missing-array"),
        pytest.param(lambda data, tmp: _write_npz(tmp / "x.npz", format_version=np.array(99)),
                     "format version 99, supported: 1", id="future-version"),
    ],
)
def test_unreadable_npz_is_a_value_error_naming_the_file(tmp_path, damage, reason) -> None:
    _, data = small_npz(tmp_path)
    path = tmp_path / "lateral.npz"
    path.write_bytes(damage(data, tmp_path))
    with pytest.raises(ValueError, match=rf"^{re.escape(str(path))}: not a readable NumpyPolicy export \(.*"
                                         rf"{re.escape(reason)}") as error:
        NumpyPolicy.load_npz(path)
    assert "\n" not in str(error.value)


def test_npz_with_arrays_that_do_not_chain_or_a_plain_npy_is_a_value_error(tmp_path) -> None:
    policy, _ = small_npz(tmp_path)
    with np.load(tmp_path / "good.npz", allow_pickle=False) as f:
        arrays = dict(f)
    arrays["weight_1"] = arrays["weight_1"][:, :10]
    np.savez(tmp_path / "bad.npz", **arrays)
    with pytest.raises(ValueError, match=r"bad\.npz: not a readable NumpyPolicy export \(ValueError: Layer 1"):
        NumpyPolicy.load_npz(tmp_path / "bad.npz")
    np.save(tmp_path / "array.npy", np.ones(3))
    with pytest.raises(ValueError, match=r"array\.npy: not a readable NumpyPolicy export \(a single \.npy array"):
        NumpyPolicy.load_npz(tmp_path / "array.npy")


def test_missing_npz_stays_file_not_found(tmp_path) -> None:
    with pytest.raises(FileNotFoundError, match="nowhere.npz"):
        NumpyPolicy.load_npz(tmp_path / "nowhere.npz")


def test_from_zip_equals_from_model(tmp_path) -> None:
    for algo, action_space, activation in [
        (PPO, spaces.Discrete(6), th.nn.ReLU),
        (MaskableA2C, spaces.MultiDiscrete([4, 4]), th.nn.ELU),
    ]:
        model = make_model(algo, action_space, activation)
        model.save(tmp_path / "model.zip")
        from_zip = NumpyPolicy.from_zip(tmp_path / "model.zip")
        obs = random_obs(300)
        np.testing.assert_array_equal(from_zip.logits(obs), NumpyPolicy.from_model(model).logits(obs))
        np.testing.assert_array_equal(from_zip.predict(obs), model.predict(obs, deterministic=True)[0])
    # Default activation (no activation_fn in policy_kwargs) is SB3's Tanh
    model = A2C(
        "MlpPolicy", SpacesEnv(spaces.Box(-1, 1, (5,), np.float32), spaces.Discrete(3)), seed=0, device="cpu"
    )
    model.save(tmp_path / "default.zip")
    assert NumpyPolicy.from_zip(tmp_path / "default.zip").activation == "tanh"


def test_npz_inference_does_not_import_torch(tmp_path) -> None:
    model = make_model(A2C, spaces.MultiDiscrete([9, 9]), th.nn.ELU)
    NumpyPolicy.from_model(model).save_npz(tmp_path / "policy.npz")
    obs = random_obs(5)
    np.save(tmp_path / "obs.npy", obs)
    script = textwrap.dedent(
        f"""
        import sys
        import numpy as np
        from hrl_highway.agents.numpy_policy import NumpyPolicy
        policy = NumpyPolicy.load_npz({str(tmp_path / "policy.npz")!r})
        actions = policy.predict(np.load({str(tmp_path / "obs.npy")!r}))
        assert "torch" not in sys.modules, "torch was imported"
        print(actions.tolist())
        """
    )
    out = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, check=True, timeout=60
    )
    assert eval(out.stdout) == model.predict(obs, deterministic=True)[0].tolist()


def test_unsupported_models_are_rejected() -> None:
    box_actions = A2C(
        "MlpPolicy", SpacesEnv(spaces.Box(-1, 1, (3,), np.float32), spaces.Box(-1, 1, (2,))), device="cpu"
    )
    with pytest.raises(ValueError, match="Discrete and MultiDiscrete"):
        NumpyPolicy.from_model(box_actions)
    int_obs = A2C("MlpPolicy", SpacesEnv(spaces.Box(0, 9, (3,), np.int64), spaces.Discrete(2)), device="cpu")
    with pytest.raises(ValueError, match="float Box"):
        NumpyPolicy.from_model(int_obs)
    leaky = make_model(A2C, spaces.Discrete(3), th.nn.LeakyReLU)
    with pytest.raises(ValueError, match="Unsupported layer"):
        NumpyPolicy.from_model(leaky)


def test_stacked_policies_answer_each_network_alone() -> None:
    from hrl_highway.agents.numpy_policy import StackedPolicies

    lateral = NumpyPolicy.from_model(make_model(action_space=spaces.Discrete(9), obs_shape=(6,), seed=3))
    longitudinal = NumpyPolicy.from_model(make_model(action_space=spaces.Discrete(9), obs_shape=(7,), seed=4))
    stacked = StackedPolicies([lateral, longitudinal])
    obs_lat, obs_lon = random_obs(200, (6,), seed=5), random_obs(200, (7,), seed=6)
    actions = stacked.predict([obs_lat, obs_lon])
    assert actions.shape == (2, 200) and actions.dtype == np.int64
    # the stacked product rounds like the batch of each network, so the actions agree (logits within rounding)
    np.testing.assert_array_equal(actions[0], lateral.predict(obs_lat))
    np.testing.assert_array_equal(actions[1], longitudinal.predict(obs_lon))
    assert len(set(actions[0].tolist())) > 3  # the networks' actions vary
    # a row's answer does not depend on its batch
    for i in (0, 17, 199):
        np.testing.assert_array_equal(stacked.predict([obs_lat[i : i + 1], obs_lon[i : i + 1]])[:, 0], actions[:, i])
    other = NumpyPolicy.from_model(make_model(action_space=spaces.Discrete(9), net_arch=(32, 64)))
    assert StackedPolicies.incompatibility([lateral, other]) == "layer sizes differ"
    with pytest.raises(ValueError, match="cannot stack these networks: action spaces differ"):
        StackedPolicies([lateral, NumpyPolicy.from_model(make_model())])


def make_saturated_model(obs_shape=(7,), saturated=(4,), saturation=4.0, seed=0) -> A2C:
    """An A2C whose network bounds the inputs at ``saturated`` with the learners' ``SaturatedInputs``."""
    from hrl_highway.agents.saturated_inputs import SaturatedInputs

    env = SpacesEnv(spaces.Box(-np.inf, np.inf, obs_shape, np.float32), spaces.Discrete(9))
    model = A2C("MlpPolicy", env, seed=seed, device="cpu", policy_kwargs=dict(
        net_arch=dict(pi=[64, 64], vf=[32]), activation_fn=th.nn.ELU, features_extractor_class=SaturatedInputs,
        features_extractor_kwargs=dict(saturated_inputs=list(saturated), saturation=saturation)))
    gen = th.Generator().manual_seed(seed)
    with th.no_grad():
        for p in model.policy.parameters():
            p.add_(0.3 * th.randn(p.shape, generator=gen))
    return model


def test_saturated_inputs_act_as_the_sb3_model_from_model_zip_and_npz(tmp_path) -> None:
    """A network saved with ``SaturatedInputs`` bounds its own inputs in every form: SB3's ``predict``, the numpy
    export from the model, from the zip and from the npz (format 2) choose the same actions; an input of 20 (a gap
    of 200 m) acts as one of 4, unlike in the network without the bound."""
    model = make_saturated_model()
    obs = random_obs(400, (7,))
    obs[:, 4] = np.abs(obs[:, 4]) * 7.0  # gaps of 0-60 (0-600 m)
    expected, _ = model.predict(obs, deterministic=True)
    model.save(tmp_path / "model.zip")
    from_model, from_zip = NumpyPolicy.from_model(model), NumpyPolicy.from_zip(tmp_path / "model.zip")
    from_model.save_npz(tmp_path / "policy.npz")
    from_npz = NumpyPolicy.load_npz(tmp_path / "policy.npz")
    for policy in (from_model, from_zip, from_npz):
        assert policy.saturated_inputs.tolist() == [4] and policy.saturation == 4.0
        np.testing.assert_array_equal(policy.predict(obs), expected)
        np.testing.assert_array_equal([policy.predict(o) for o in obs[:20]], expected[:20])
    assert int(np.load(tmp_path / "policy.npz")["format_version"]) == 2
    with th.no_grad():
        features = model.policy.extract_features(th.as_tensor(obs), model.policy.pi_features_extractor).numpy()
    np.testing.assert_allclose(features[:, 4], 4.0 * np.tanh(obs[:, 4] / 4.0), rtol=1e-6)
    np.testing.assert_array_equal(features[:, :4], obs[:, :4])
    far, farther = obs[:1].copy(), obs[:1].copy()
    far[0, 4], farther[0, 4] = 20.0, 40.0
    np.testing.assert_allclose(from_npz.logits(far), from_npz.logits(farther), atol=1e-3)  # both nearly 4
    plain = NumpyPolicy([w.T for w in from_npz._weights_t], from_npz._biases, "elu", nvec=[9], obs_shape=(7,),
                        discrete=True)  # the same weights without the bound
    assert not np.allclose(plain.logits(far), plain.logits(farther), atol=1e-3)  # unbounded, 20 and 40 differ


def test_stacked_policies_bound_each_network_s_own_inputs() -> None:
    from hrl_highway.agents.numpy_policy import StackedPolicies

    lateral = NumpyPolicy.from_model(make_model(action_space=spaces.Discrete(9), obs_shape=(6,), seed=3))
    longitudinal = NumpyPolicy.from_model(make_saturated_model(seed=4))
    stacked = StackedPolicies([lateral, longitudinal])
    obs_lat, obs_lon = random_obs(200, (6,), seed=5), random_obs(200, (7,), seed=6)
    obs_lon[:, 4] = np.abs(obs_lon[:, 4]) * 7.0
    actions = stacked.predict([obs_lat, obs_lon])
    np.testing.assert_array_equal(actions[0], lateral.predict(obs_lat))
    np.testing.assert_array_equal(actions[1], longitudinal.predict(obs_lon))
    assert obs_lon[:, 4].max() > 20.0  # the caller's observations are not changed in place


@pytest.mark.parametrize("saturated, as_slice", [((2, 3), True), ((1, 4), False), ((4,), True)])
def test_saturated_inputs_consecutive_or_not_act_as_the_sb3_model(saturated, as_slice) -> None:
    """Consecutive saturated inputs are bounded through a slice, others through their indices: both choose SB3's
    actions, for a batch and one observation at a time, and leave the caller's observations as they were."""
    model = make_saturated_model(saturated=saturated, seed=7)
    obs = random_obs(300, (7,), seed=8)
    obs[:, list(saturated)] = np.abs(obs[:, list(saturated)]) * 7.0
    given = obs.copy()
    expected, _ = model.predict(obs, deterministic=True)
    policy = NumpyPolicy.from_model(model)
    assert (policy._saturated_slice is not None) == as_slice
    np.testing.assert_array_equal(policy.predict(obs), expected)
    np.testing.assert_array_equal([policy.predict(o) for o in obs[:30]], expected[:30])
    np.testing.assert_array_equal(obs, given)
