"""The MuJoCo Warp backend (impl=warp) against MuJoCo C and the JAX backend, on the CPU (Warp
runs its kernels on the CPU too; the GPU is where it is fast). Skipped where warp is absent."""

import warnings

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from mjxfoot.envs import wrappers
from mjxfoot.envs.config import EnvConfig
from mjxfoot.envs.imitation import ImitationEnv, _subtree_mask
from mjxfoot.errors import MjxfootError
from mjxfoot.mjx_import import mjx
from mjxfoot.model import backend
from mjxfoot.validate import flex_fidelity as ff
from mjxfoot.validate import mjx_parity as mp

pytestmark = pytest.mark.slow

needs_warp = pytest.mark.skipif(not backend.warp_installed(),
                                reason="warp-lang not installed (pip install 'mjxfoot[warp]')")
WORLDS = 2  # as tests/test_env.py: the JAX env step comes from the persistent cache


def test_unknown_impl_is_named():
    with pytest.raises(MjxfootError, match="impl='cuda'"):
        backend.check_impl("cuda")


def test_gpu_without_warp_warns_once(monkeypatch):
    """A GPU run without MuJoCo Warp falls back to the JAX backend, and says so once."""
    monkeypatch.setattr(jax, "default_backend", lambda: "gpu")
    monkeypatch.setattr(jax, "device_count", lambda: 1)
    monkeypatch.setattr(backend, "warp_installed", lambda: False)
    backend._warn_no_warp.cache_clear()
    with pytest.warns(UserWarning, match=r"pip install 'mjxfoot\[warp\]'"):
        assert backend.default_impl() == "jax"
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert backend.gpu_impl() == "jax"
    monkeypatch.setattr(backend, "warp_installed", lambda: True)
    assert backend.default_impl() == "warp"


def test_com_velocity_from_public_fields_equals_mujoco(built):
    """The env's COM velocity (any backend) against MuJoCo C's subtree_linvel and MJX's."""
    env = ImitationEnv.__new__(ImitationEnv)  # only the index arrays _com_vel needs
    m = built["rigid"].mjx_model
    env.pelvis = m.body("pelvis").id
    env._subtree = jnp.asarray(_subtree_mask(m, env.pelvis))
    env._body_mass, env._body_root = jnp.asarray(m.body_mass, jnp.float32), m.body_rootid
    d = mujoco.MjData(m)
    d.qpos[:] = m.key_qpos[0]
    d.qvel[:] = np.random.default_rng(0).normal(0, 1, m.nv)
    mujoco.mj_forward(m, d)
    mujoco.mj_subtreeVel(m, d)
    mx = mjx.put_model(m)
    # kinematics and the COM quantities only: what cvel, xipos and subtree_com come from (a
    # whole mjx.forward, collision and solver included, is a 30 s compile on a CPU)
    velocities = jax.jit(lambda dx: mjx.com_vel(mx, mjx.com_pos(mx, mjx.kinematics(mx, dx))))
    dx = velocities(mjx.make_data(mx).replace(qpos=d.qpos, qvel=d.qvel))
    ours = np.asarray(env._com_vel(dx))
    np.testing.assert_allclose(ours, d.subtree_linvel[env.pelvis], atol=2e-5)
    theirs = mjx.subtree_vel(mx, dx)._impl.subtree_linvel[env.pelvis]
    np.testing.assert_allclose(ours, theirs, atol=1e-6)


@needs_warp
@pytest.mark.parametrize("variant", ["rigid", "flex"])
def test_warp_tendons_and_rollout_match_c(built, variant):
    m = built[variant].mjx_model
    t = mp.tendon_report(m, n_poses=8, impl="warp")
    assert t["max_abs_m"] < 1e-5, t  # measured 3e-7 m over all tendons (flex: + 612 edges)
    r = mp.rollout_report(m, steps=30, impl="warp")
    assert r["finite"] and r["max_qpos_dev"] < 1e-3, r  # measured 4e-5 (JAX backend: 3e-2)


@needs_warp
@pytest.mark.parametrize("variant", ["flex", "flex-native"])
def test_foot_rigs_in_warp_track_c(right_foot, variant):
    """validate-flex --impl warp: the emulated and MuJoCo's own flex foot, dropped 1 cm onto the
    floor under 60 kg, step in MuJoCo Warp as in MuJoCo C (on the CPU about 3e-5 mm apart)."""
    r = ff.mjx_vs_c_rig(right_foot, steps=100, variant=variant, impl="warp")
    assert r["finite"] and r["rig_height_max_dev_mm"] < 0.05 and r["vertex_max_dev_mm"] < 0.05, r


@pytest.fixture(scope="module")
def warp_env(model_dir):
    return ImitationEnv(EnvConfig.tiny(impl="warp"), model_dir=model_dir)


@needs_warp
def test_warp_env_auto_resets_one_world_and_keeps_the_others(warp_env):
    env = warp_env
    reset = jax.jit(lambda k: wrappers.batch_reset(env, k, WORLDS))
    step = jax.jit(wrappers.batch_step(env))
    s = reset(jax.random.PRNGKey(0))
    assert s.obs.shape == (WORLDS, env.obs_size)
    a = jnp.zeros((WORLDS, env.action_size))
    s1 = step(s, a)
    assert bool(jnp.all(jnp.isfinite(s1.obs))) and np.all(np.asarray(s1.info["step"]) == 1)
    # world 1 falls (pelvis 1 m below its place: pelvis_ty is the model's vertical root joint);
    # it alone restarts at step 0
    adr = env.built.model.joint("pelvis_ty").qposadr[0]
    low = s1.data.qpos.at[1, adr].add(-1.0)
    s2 = step(s1.replace(data=s1.data.replace(qpos=low)), a)
    assert bool(s2.terminated[1]) and int(s2.info["step"][1]) == 0
    assert int(s2.info["step"][0]) == 2 and not bool(s2.terminated[0])
    assert bool(jnp.all(jnp.isfinite(s2.obs)))


@needs_warp
def test_warp_evaluator_sizes_its_contact_buffer_for_the_batch(warp_env, capfd):
    """The evaluator's worlds share one warp contact buffer: sized for one world, warp prints
    'overflow' and drops the other worlds' contacts (feet sink, the eval reports falls)."""
    from mjxfoot.rollout.batched import make_evaluator

    run = make_evaluator(warp_env, lambda _, obs: jnp.zeros((obs.shape[0], 100)), 16, steps=2)
    metrics, _ = jax.block_until_ready(run(None, jax.random.PRNGKey(0)))
    assert np.isfinite(float(metrics["eval/episode_return"]))
    assert "overflow" not in capfd.readouterr().out
