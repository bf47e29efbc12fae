"""The imitation environment on the CPU: compiled once per module, tiny settings."""

import copy
import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjxfoot.config_io import ConfigError
from mjxfoot.envs import wrappers
from mjxfoot.envs.config import EnvConfig
from mjxfoot.envs.imitation import ImitationEnv, any_fall
from mjxfoot.model import backend

WORLDS = 2


@pytest.fixture(scope="module")
def env(model_dir):
    return ImitationEnv(EnvConfig.tiny(), model_dir=model_dir)


@pytest.fixture(scope="module")
def floor_env(model_dir):
    """The rigid feet on the OpenSim walk's floor clip in MuJoCo C (one model build, read by the
    tests of the reference's feet and centre of mass)."""
    from mjxfoot.rollout.c import c_env

    cfg = dataclasses.replace(EnvConfig.tiny(), clip="models/clips/opensim_walk_cycle_floor.npz")
    return c_env(cfg, model_dir)


@pytest.fixture(scope="module")
def fns(env):
    """The batched reset and step only: every test here runs on them, as training does (a
    one-world reset and step beside them would be two more programs, about 80 s of compiling
    on this CPU)."""
    return {"batch_step": jax.jit(wrappers.batch_step(env)),
            "batch_reset": jax.jit(lambda k: wrappers.batch_reset(env, k, WORLDS))}


def terms_of(env, data, info):
    """The env's (reward terms, fall causes) of a Data, jitted."""
    return jax.jit(lambda d, i: env.terms(env.view(d), i))(data, info)


def world(states, i=0):
    return jax.tree.map(lambda x: x[i], states)


def test_same_spaces_for_rigid_and_flex(env, model_dir):
    flex = ImitationEnv(EnvConfig.tiny(variant="flex"), model_dir=model_dir)
    key = jax.random.PRNGKey(0)
    shape = lambda e: jax.eval_shape(e.reset, key).obs.shape  # noqa: E731 (traced, not compiled)
    assert shape(env) == shape(flex) == (env.obs_size,)
    assert env.action_size == flex.action_size == 100
    assert flex.obs_layout == env.obs_layout
    assert 500 <= env.obs_size <= 600  # the paper's observation has 552 values


def test_reference_state_scores_max_tracking(env, fns):
    state = world(fns["batch_reset"](jax.random.PRNGKey(3)))
    terms, causes = terms_of(env, state.data, state.info)
    assert float(terms["joint_pos"]) == pytest.approx(1.0, abs=1e-5)
    assert float(terms["joint_vel"]) == pytest.approx(1.0, abs=1e-4)
    assert set(causes) == set(ImitationEnv.FALL_CAUSES)
    assert not bool(any_fall(causes)) and float(terms["healthy"]) == 1.0


def test_root_lag_ends_an_episode_only_when_asked(env, fns):
    """Standing still while the reference walks on: a fall with `max_root_lag`, else not."""
    state = world(fns["batch_reset"](jax.random.PRNGKey(3)))
    forward = env.skel_q[env.forward]
    behind = state.data.replace(qpos=state.data.qpos.at[forward].add(-0.6))
    lagging = copy.copy(env)
    lagging.config = dataclasses.replace(env.config, max_root_lag=0.5)
    assert not bool(any_fall(terms_of(env, behind, state.info)[1]))  # off by default
    causes = terms_of(lagging, behind, state.info)[1]
    assert [k for k, v in causes.items() if bool(v)] == ["root_lag"]  # and nothing else trips
    terms = terms_of(lagging, state.data, state.info)
    assert not bool(any_fall(terms[1])) and float(terms[0]["healthy"]) == 1.0  # on the reference


def test_same_key_same_rollout_and_finite(env, fns):
    def rollout(seed):
        s = fns["batch_reset"](jax.random.PRNGKey(seed))
        key = jax.random.PRNGKey(seed + 100)
        out = []
        for _ in range(3):
            key, k = jax.random.split(key)
            a = jax.random.uniform(k, (WORLDS, env.action_size), minval=-1, maxval=1)
            s = fns["batch_step"](s, a)
            out.append(np.asarray(s.data.qpos))
        return np.array(out)

    a, b = rollout(1), rollout(1)
    np.testing.assert_array_equal(a, b)
    assert np.isfinite(a).all()
    assert not np.array_equal(a, rollout(2))


def test_nonfinite_world_is_reset_and_counted(env, fns):
    states = fns["batch_reset"](jax.random.PRNGKey(5))
    actions = jnp.zeros((WORLDS, env.action_size))
    clean = fns["batch_step"](states, actions)
    poisoned = states.replace(data=states.data.replace(
        qvel=states.data.qvel.at[0].set(jnp.nan)))
    out = fns["batch_step"](poisoned, actions)
    counts = np.asarray(out.metrics["perf/nonfinite_resets"])
    np.testing.assert_array_equal(counts, [1.0, 0.0])
    assert np.isfinite(np.asarray(out.obs)).all() and float(out.reward[0]) == 0.0
    assert bool(out.terminated[0]) and int(out.info["step"][0]) == 0
    # the other world is exactly what it would have been without the poisoned one
    np.testing.assert_array_equal(np.asarray(out.data.qpos[1]), np.asarray(clean.data.qpos[1]))


def test_termination_and_truncation_flags(env, fns):
    """World 0 at its episode's last step truncates; world 1 dropped 0.6 m falls; each flag
    alone, and both worlds start again (the auto-reset) at step 0."""
    state = fns["batch_reset"](jax.random.PRNGKey(7))
    height = env.built.skeletal_qpos[env.skeletal_names.index("pelvis_ty")]
    steps = state.info["step"].at[0].set(env.config.episode_steps - 1)
    qpos = state.data.qpos.at[1, height].add(-0.6)
    out = fns["batch_step"](state.replace(data=state.data.replace(qpos=qpos),
                                          info={**state.info, "step": steps}),
                            jnp.zeros((WORLDS, env.action_size)))
    np.testing.assert_array_equal(np.asarray(out.truncated), [True, False])
    np.testing.assert_array_equal(np.asarray(out.terminated), [False, True])
    assert float(out.metrics["reward/healthy"][1]) == 0.0
    assert float(out.metrics["reward/healthy"][0]) == 1.0
    assert float(out.metrics["reward/landing"].max()) <= 0.0  # logged at weight 0
    stance = np.asarray(out.metrics["reward/stance"])  # as is the stance term, in [-1, 0]
    assert np.all((stance >= -1.0) & (stance <= 0.0))
    np.testing.assert_array_equal(np.asarray(out.info["step"]), [0, 0])
    assert float(out.metrics["perf/nonfinite_resets"].sum()) == 0.0


@pytest.mark.skipif(not backend.warp_installed(), reason="warp-lang not installed")
def test_warp_env_agrees_with_the_jax_env_on_a_control_step(env, fns, model_dir):
    """impl=warp (MuJoCo Warp) and impl=jax from the same reset: same dynamics and reward, both
    through the batch functions (`batch_reset` splits its key into the worlds' keys)."""
    warp_env = ImitationEnv(EnvConfig.tiny(impl="warp"), model_dir=model_dir)
    reset = jax.jit(lambda k: wrappers.batch_reset(warp_env, k, WORLDS))
    step = jax.jit(wrappers.batch_step(warp_env))
    key, a = jax.random.PRNGKey(1), jnp.full((WORLDS, env.action_size), -0.5)
    s, start = reset(key), fns["batch_reset"](key)
    np.testing.assert_allclose(s.obs, start.obs, atol=1e-3)
    theirs, ours = step(s, a), fns["batch_step"](start, a)
    for out in (theirs, ours):  # no auto-reset in between
        assert not np.asarray(out.terminated | out.truncated).any()
    np.testing.assert_allclose(theirs.data.qpos, ours.data.qpos, atol=5e-3)
    np.testing.assert_allclose(theirs.reward, ours.reward, rtol=2e-2)


def test_flex_edges_builds_the_foot_the_config_names(model_dir):
    """`env.flex_edges`: 'linear' (the default) holds each edge on a fixed tendon of its ends'
    radial DoFs, with the same equality rows as the spatial tendons of 'equality'; a config
    saved before the field existed reads as 'equality', the foot it trained on; a construction
    that fails validate-flex is refused by its config key, before any model is built."""
    import mujoco

    from mjxfoot import config_io
    from mjxfoot import constants as c

    def edge_wraps(config):
        m = ImitationEnv(dataclasses.replace(config, impl="c"), model_dir=model_dir).built.model
        edges = [i for i in range(m.ntendon) if m.tendon(i).name.startswith(c.EDGE_TENDON)]
        wraps = {int(t) for i in edges for t in
                 m.wrap_type[m.tendon_adr[i]:m.tendon_adr[i] + m.tendon_num[i]]}
        return m, len(edges), wraps

    assert EnvConfig().flex_edges == "linear"
    assert config_io.from_dict(EnvConfig, {"variant": "flex"}).flex_edges == "equality"
    assert config_io.from_dict(EnvConfig, {"flex_edges": "linear"}).flex_edges == "linear"
    spatial, n, spatial_wraps = edge_wraps(EnvConfig.tiny(variant="flex", flex_edges="equality"))
    linear, n_linear, linear_wraps = edge_wraps(EnvConfig.tiny(variant="flex"))
    assert n == n_linear > 400 and linear.neq == spatial.neq and linear.nv == spatial.nv
    assert spatial_wraps == {int(mujoco.mjtWrap.mjWRAP_SITE)}
    assert linear_wraps == {int(mujoco.mjtWrap.mjWRAP_JOINT)}
    with pytest.raises(ConfigError, match="env.flex_edges='spring'"):
        ImitationEnv(EnvConfig.tiny(variant="flex", flex_edges="spring"), model_dir=model_dir)


def test_reference_is_grounded_for_each_foot(model_dir):
    """Each clip frame's root height is shifted so the variant's lowest contact point touches
    the floor: the shipped clip floats the rigid model up to ~27 mm in mid-stance and sinks the
    flex foot ~31 mm at heel strike; grounded, any phase starts within 0.5 mm of the floor.
    Only the height column changes; `ground_reference=False` keeps the clip's heights. Per
    foot (`foot_heights`): in every frame one foot is down, and each is in swing for part of the
    cycle (humans: about 40 %)."""
    import mujoco

    from mjxfoot import constants as c
    from mjxfoot.envs.reference import foot_heights, lookup, lowest_point

    def heights(env, phases):
        m, d = env.built.model, mujoco.MjData(env.built.model)
        out = []
        for t in phases:
            mujoco.mj_resetDataKeyframe(m, d, m.key(c.INIT_KEY).id)
            d.qpos[env.built.skeletal_qpos] = np.asarray(lookup(env.ref, t)[0])
            mujoco.mj_fwdPosition(m, d)
            out.append(lowest_point(m, d))
        return np.array(out)

    for variant in ("rigid", "flex"):
        env = ImitationEnv(EnvConfig.tiny(variant=variant, impl="c"), model_dir=model_dir)
        raw = ImitationEnv(EnvConfig.tiny(variant=variant, ground_reference=False, impl="c"),
                           model_dir=model_dir)
        phases = np.random.default_rng(0).uniform(0.0, env.ref.period, 12)
        assert np.abs(heights(env, phases)).max() < 5e-4, variant
        assert np.abs(heights(raw, phases)).max() > 1e-2, variant  # what grounding fixes
        assert 0 < np.abs(env.ground_shift).max() < 0.05
        h = env.skeletal_names.index(c.HEIGHT_JOINT)
        others = np.arange(len(env.skeletal_names)) != h
        np.testing.assert_array_equal(np.asarray(env.ref.qpos)[:, others],
                                      np.asarray(raw.ref.qpos)[:, others])
        dz = np.asarray(env.ref.qvel)[:, h] - np.asarray(raw.ref.qvel)[:, h]
        dt = env.ref.dt  # the height velocity follows the shift (the clip loops)
        expect = (np.roll(env.ground_shift, -1) - np.roll(env.ground_shift, 1)) / (2 * dt)
        np.testing.assert_allclose(dz, expect, atol=1e-4)
        feet = foot_heights(env.ref, env.built.model, env.built.skeletal_qpos)
        assert np.abs(feet.min(axis=1)).max() < 5e-4, variant
        swing = (feet > 5e-3).mean(axis=0)
        assert np.all((0.3 < swing) & (swing < 0.6)), (variant, swing)


def test_fall_cause_rates_count_episodes_per_test():
    from mjxfoot.rollout.c import fall_cause_rates

    rates = fall_cause_rates([("pelvis_height", "trunk_tilt"), (), ("pelvis_height",),
                              ("nonfinite",)])
    assert rates == {"eval/fall_cause/pelvis_height": 0.5, "eval/fall_cause/trunk_tilt": 0.25,
                     "eval/fall_cause/tracking": 0.0, "eval/fall_cause/root_lag": 0.0,
                     "eval/fall_cause/nonfinite": 0.25}


def test_evaluator_counts_each_cause_at_the_fall_step_only():
    from types import SimpleNamespace

    from mjxfoot.rollout.batched import CAUSES, _count_causes

    counts = {k: jnp.zeros(3) for k in CAUSES}
    tripped = {k: jnp.array([True, True, False]) for k in ImitationEnv.FALL_CAUSES}
    nxt = SimpleNamespace(terminated=jnp.array([True, True, False]))
    # world 0 falls now; world 1 fell before (not alive); world 2 blows up
    out = _count_causes(counts, tripped, jnp.array([True, False, True]), nxt,
                        jnp.array([True, True, False]))
    for k in ImitationEnv.FALL_CAUSES:
        np.testing.assert_array_equal(out[k], [1.0, 0.0, 0.0])
    np.testing.assert_array_equal(out["nonfinite"], [0.0, 0.0, 1.0])


def test_landing_term_reads_how_fast_the_feet_come_down(model_dir):
    """The optional landing term: the heel and toe points of a body dropped at 0.5 m/s from
    standing come down at 0.5 m/s at their capsules' heights; rising, or far up, scores 0."""
    import mujoco

    from mjxfoot.envs import rewards
    from mjxfoot.rollout.c import c_env, view

    env = c_env(EnvConfig.tiny(), model_dir)
    m = env.built.model
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("init").id)
    d.qvel[:] = 0.0
    d.qvel[m.jnt_dofadr[m.joint("pelvis_ty").id]] = -0.5
    mujoco.mj_forward(m, d)
    v_z, height = (np.asarray(x) for x in env.landing_points(view(m, d, env.pelvis)))
    np.testing.assert_allclose(v_z, -0.5, atol=1e-6)
    floor = m.geom("floor").id
    gaps = [mujoco.mj_geomDistance(m, d, m.geom(n).id, floor, 1.0, None)
            for n in ("calcn_skin_1_r", "toes_skin_2_r")]
    assert np.all(np.abs(height[:2] - gaps) < 0.005) and np.all(height > 0)
    h0 = env.config.landing_height
    expected = -np.sum(0.25 * np.exp(-height / h0))
    assert float(rewards.landing(v_z, height, h0)) == pytest.approx(expected, rel=1e-5)
    assert float(rewards.landing(-v_z, height, h0)) == 0.0  # rising
    assert float(rewards.landing(v_z, height + 1.0, h0)) > -1e-30  # a metre up


def test_stance_term_reads_whether_each_foot_is_down_when_the_clips_is(floor_env):
    """The optional stance term: each foot's lowest contact point, read from the env's view,
    is the reference's own foot height (`reference.foot_heights`); the floor clip's feet are
    down in about two thirds of its frames; posed as the reference, the term scores near its
    best (0), and a foot a metre up where the clip's is down costs half its range."""
    import mujoco

    from mjxfoot.envs import rewards
    from mjxfoot.envs.reference import foot_heights
    from mjxfoot.rollout.c import view

    env, cfg = floor_env, floor_env.config
    m = env.built.model
    heights = foot_heights(env.ref, m, env.built.skeletal_qpos)
    down = np.asarray(env._stance[0])
    np.testing.assert_array_equal(down, heights < cfg.stance_height)
    assert np.all((down.mean(axis=0) > 0.6) & (down.mean(axis=0) < 0.75))  # measured 0.675
    assert np.all(down.max(axis=1) == 1.0)  # a foot down in every frame of a walk
    d = mujoco.MjData(m)
    scores = []
    for i in range(0, len(heights), 5):
        mujoco.mj_resetDataKeyframe(m, d, m.key("init").id)
        d.qpos[env.built.skeletal_qpos] = np.asarray(env.ref.qpos[i])
        mujoco.mj_forward(m, d)
        bottoms = np.asarray(env.foot_bottoms(view(m, d, env.pelvis)))
        np.testing.assert_allclose(bottoms, heights[i], atol=1e-6)
        scores.append(float(rewards.stance(jnp.asarray(bottoms), down[i], cfg.stance_height)))
    assert -0.02 < np.mean(scores) <= 0.0  # measured -0.007: the term's soft edge
    one_up = rewards.stance(jnp.asarray([0.0, 1.0]), jnp.asarray([1.0, 1.0]), cfg.stance_height)
    assert float(one_up) == pytest.approx(-0.5)


def test_com_height_term_follows_the_references_centre_of_mass(floor_env):
    """The optional centre-of-mass height term: posed as the reference at any time, between
    frames included, the body's COM is the reference's (`reference.com_heights`) and the term
    pays its whole 1; the body 2 cm low pays exp(-4) at the 1 cm scale. The floor clip's COM
    rises and falls 3-5 cm a cycle (measured 3.7), the vertical bob of a walk."""
    import mujoco

    from mjxfoot import constants as c
    from mjxfoot.envs.reference import lookup
    from mjxfoot.rollout.c import view

    env = floor_env
    m, d = env.built.model, mujoco.MjData(env.built.model)
    z_ref = np.asarray(env.com_height_ref)
    assert 0.03 < np.ptp(z_ref) < 0.05
    h = env.skeletal_names.index(c.HEIGHT_JOINT)
    for t in (0.0, 0.123, 0.5, env.ref.period - 0.004):
        q = np.asarray(lookup(env.ref, jnp.asarray(t))[0])
        for drop, want in ((0.0, 1.0), (0.02, np.exp(-4.0))):
            mujoco.mj_resetDataKeyframe(m, d, m.key("init").id)
            d.qpos[env.built.skeletal_qpos] = q
            d.qpos[env.built.skeletal_qpos[h]] -= drop
            mujoco.mj_forward(m, d)
            terms, _ = env.terms(view(m, d, env.pelvis), {"t0": t, "step": 0})
            # between frames the COM is not linear in the pose: within 0.5 mm
            assert float(terms["com_height"]) == pytest.approx(want, rel=0.01, abs=2e-3)


def test_reference_forward_speed_is_its_centre_of_mass_velocity(floor_env):
    """`reference.com_forward_speeds`, the analysis's reference speed swing: central
    differences of the posed frames' centre of mass round the loop average exactly one loop's
    advance a period, and match the centre of mass's velocity from the clip's own joint
    velocities (J_com qdot, `mj_subtreeVel`) within 1 mm/s at every frame. The OpenSim walk's
    centre of mass swings 6-8 % about its mean speed (measured 7.2 %)."""
    import mujoco

    from mjxfoot import constants as c
    from mjxfoot.envs.reference import com_forward_speeds

    env = floor_env
    m, d, built = env.built.model, mujoco.MjData(env.built.model), env.built
    v = com_forward_speeds(env.ref, m, built.skeletal_qpos, env.pelvis)
    f = env.skeletal_names.index(c.FORWARD_JOINT)
    assert v.mean() == pytest.approx(float(env.ref.advance[f]) / env.ref.period, rel=1e-6)
    from_qvel = []
    for q, qd in zip(np.asarray(env.ref.qpos, float), np.asarray(env.ref.qvel, float),
                     strict=True):
        mujoco.mj_resetDataKeyframe(m, d, m.key(c.INIT_KEY).id)
        d.qpos[built.skeletal_qpos], d.qvel[:] = q, 0.0
        d.qvel[built.skeletal_qvel] = qd
        mujoco.mj_forward(m, d)
        mujoco.mj_subtreeVel(m, d)
        from_qvel.append(d.subtree_linvel[env.pelvis, 0])
    np.testing.assert_allclose(v, from_qvel, atol=1e-3)
    assert 0.06 < v.std() / v.mean() < 0.08


def test_grf_term_reads_the_floors_force_from_the_centre_of_mass(model_dir):
    """The optional vertical-force term: the body's vertical momentum changes by gravity and the
    floor alone, so the force it reads over a control step of the deformable foot is MuJoCo's
    summed contact normal force over that step's substeps (one substep late: the velocities a
    step leaves are its last forward's) within 0.01 BW, under random excitations that make it
    swing from 0.6 to 2.7 BW. Its target is the floor clip's implied force (0.71-1.28 BW,
    `retarget.stance`'s report of it), and the term pays 1 on it, exp(-1) one scale off."""
    import mujoco

    from mjxfoot.analysis.record import normal_forces
    from mjxfoot.envs import rewards
    from mjxfoot.envs.reference import interpolate
    from mjxfoot.rollout.c import c_env, reference_state, view

    cfg = dataclasses.replace(EnvConfig.tiny(), variant="flex",
                              clip="models/clips/opensim_walk_cycle_floor_flex.npz")
    env = c_env(cfg, model_dir)
    m = env.built.model
    d = mujoco.MjData(m)
    assert 0.66 < float(env.grf_ref.min()) < 0.76 and 1.22 < float(env.grf_ref.max()) < 1.34
    bw = float(np.sum(m.body_mass)) * env.gravity

    def floor_force():  # the analysis's vertical GRF: the floor is flat, its normals vertical
        return float(normal_forces(m, d, d.ncon).sum()) / bw

    reference_state(env, m, d, 0.3)
    rng = np.random.default_rng(0)
    mujoco.mj_step(m, d)  # from here on every velocity read is one substep late alike
    before, last = float(view(m, d, env.pelvis).com_vel[2]), floor_force()
    read, summed = [], []
    for _ in range(8):
        d.ctrl[:] = rng.uniform(0.0, 1.0, m.nu)
        forces = [last]
        for _ in range(cfg.substeps):
            mujoco.mj_step(m, d)
            forces.append(floor_force())
        after = float(view(m, d, env.pelvis).com_vel[2])
        read.append(float(rewards.vertical_force(before, after, cfg.ctrl_dt, env.gravity)))
        summed.append(np.mean(forces[:-1]))
        before, last = after, forces[-1]
    np.testing.assert_allclose(read, summed, atol=0.01)
    assert min(summed) < 0.9 and max(summed) > 1.5
    t = jnp.asarray(0.5)
    f_ref = float(interpolate(env.ref, env.grf_ref, t - 0.5 * cfg.ctrl_dt))
    vz = jnp.asarray(0.1)
    on = env.grf_term(vz, vz - (f_ref - 1.0) * env.gravity * cfg.ctrl_dt, t)
    off = env.grf_term(vz, vz - (f_ref - 1.0 + cfg.grf_scale) * env.gravity * cfg.ctrl_dt, t)
    assert float(on) == pytest.approx(1.0, abs=1e-4)
    assert float(off) == pytest.approx(np.exp(-1.0), abs=1e-3)


def test_a_stance_weight_on_the_native_foot_is_refused(model_dir):
    """flex-native's feet are flex vertices, not geoms: the term has nothing to read there, so a
    weight on it stops before any training, naming the field and what to do."""
    from mjxfoot.envs.config import RewardWeights

    cfg = EnvConfig(variant="flex-native", impl="c", weights=RewardWeights(stance=1.0))
    with pytest.raises(ConfigError, match=r"env\.weights\.stance=1\.0.*rigid or flex"):
        ImitationEnv(cfg, model_dir)


def test_a_policy_trained_with_the_stance_term_is_evaluated_on_the_native_foot(model_dir):
    """The shipped stage-2 policy trained with the stance term; evaluating it on flex-native
    (whose feet the term cannot read) turns the term off there, and only there."""
    from mjxfoot.paths import MODELS
    from mjxfoot.policy import NumpyPolicy
    from mjxfoot.rollout.batched import policy_env

    policy = NumpyPolicy.load(MODELS / "policies" / "stage2_flex.npz")
    assert policy.meta["config"]["env"]["weights"]["stance"] > 0
    native = policy_env(policy, "flex-native", model_dir, impl="c")
    assert native.config.variant == "flex-native" and native.config.weights.stance == 0.0
    assert native.config.weights.grf == policy.meta["config"]["env"]["weights"]["grf"]
    own = policy_env(policy, "flex", model_dir, impl="c")
    assert own.config.weights.stance == policy.meta["config"]["env"]["weights"]["stance"]
