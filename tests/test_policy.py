"""The deterministic action of a policy export: the expected excitation under its noise."""

import jax.numpy as jnp
import numpy as np
import pytest

from mjxfoot.policy import FORMAT, NumpyPolicy, PolicyFormatError, expected_action, grouped_action

GROUPS, NU = 4, 10


def _dense_mean(mean, std, group_of, amplitude, squashed, n=1500):
    """The same expectation by a fine 2-D sum over +-7 std (float64): the reference."""
    t = np.linspace(-7.0, 7.0, n)
    p = np.exp(-0.5 * t**2)
    p /= p.sum()
    latent = mean[..., None] + std[..., None] * t
    if squashed:
        latent = np.tanh(latent)
    g = np.clip(latent[:, :GROUPS], -1.0, 1.0)[:, group_of]
    w = 1.0 + amplitude * np.tanh(latent[:, GROUPS:])
    u = np.clip(0.5 * (g[..., :, None] + 1.0) * w[..., None, :], 0.0, 1.0)
    return 2.0 * np.einsum("bmkj,k,j->bm", u, p, p) - 1.0


@pytest.mark.parametrize("squashed", [False, True])
@pytest.mark.parametrize("amplitude", [0.5, 1.0])
def test_expected_action_is_the_mean_over_the_noise(squashed, amplitude):
    rng = np.random.default_rng(0)
    group_of = rng.integers(0, GROUPS, NU)
    mean = rng.normal(-0.7, 0.6, (3, GROUPS + NU))  # near the lower bound, where clipping bites
    std = rng.uniform(0.1, 0.6, (3, GROUPS + NU))
    ref = _dense_mean(mean, std, group_of, amplitude, squashed)
    got = expected_action(mean.astype(np.float32), std.astype(np.float32), group_of, GROUPS,
                          amplitude, squashed)
    assert got.dtype == np.float32
    assert np.max(np.abs(got - ref)) < 1e-3
    # the mean latent's action is a different thing here (0.1-0.2 away)
    mean_latent = grouped_action(np.tanh(mean) if squashed else mean, group_of, GROUPS, amplitude)
    assert np.max(np.abs(mean_latent - ref)) > 0.05
    # jax.numpy gives the same numbers (training's evaluator uses it)
    in_jax = expected_action(jnp.asarray(mean, jnp.float32), jnp.asarray(std, jnp.float32),
                             jnp.asarray(group_of), GROUPS, amplitude, squashed, jnp)
    np.testing.assert_allclose(np.asarray(in_jax), got, atol=1e-5)


def test_expected_action_without_dynsyn():
    rng = np.random.default_rng(1)
    mean, std = rng.normal(0.0, 1.0, (2, 6)), rng.uniform(0.1, 1.0, (2, 6))
    z = mean[None] + std[None] * rng.standard_normal((400_000, 2, 6))
    for squashed, f in ((False, lambda v: np.clip(v, -1, 1)), (True, np.tanh)):
        got = expected_action(mean, std, None, 0, 0.0, squashed)
        np.testing.assert_allclose(got, f(z).mean(0), atol=5e-3)  # Monte Carlo, 4e5 samples


def _export(noise: bool) -> NumpyPolicy:
    rng = np.random.default_rng(2)
    arrays = {"format": np.array(FORMAT), "meta": np.array("{}"), "layers": np.array(1),
              "norm_mean": np.zeros(5, np.float32), "norm_var": np.ones(5, np.float32),
              "kind": np.array("gaussian"), "group_of": np.arange(NU, dtype=np.int32) % GROUPS,
              "groups": np.array(GROUPS), "amplitude": np.array(0.5, np.float32),
              "kernel_0": rng.normal(size=(5, GROUPS + NU)).astype(np.float32),
              "bias_0": np.full(GROUPS + NU, -0.8, np.float32)}
    if noise:
        arrays["log_std"] = np.full(GROUPS + NU, -1.0, np.float32)
    return NumpyPolicy(arrays, {})


def test_export_acts_by_its_expected_action():
    policy = _export(noise=True)
    obs = np.random.default_rng(3).normal(size=(4, 5)).astype(np.float32)
    mean = policy.latent(obs)
    want = expected_action(mean, np.full_like(mean, np.exp(-1.0)), policy.group_of, GROUPS, 0.5)
    np.testing.assert_allclose(policy(obs), want, atol=1e-6)
    assert not np.allclose(policy(obs), policy(obs, action="mean-latent"), atol=1e-3)
    with pytest.raises(ValueError, match="one of"):
        policy(obs, action="median")


def test_an_export_without_noise_acts_by_its_mean_latent_and_says_so():
    with pytest.warns(UserWarning, match="no noise parameters"):
        policy = _export(noise=False)
    obs = np.zeros((1, 5), np.float32)
    assert policy.default_action == "mean-latent"
    np.testing.assert_array_equal(policy(obs), policy(obs, action="mean-latent"))
    with pytest.raises(PolicyFormatError, match="--action mean-latent"):
        policy(obs, action="expected")
