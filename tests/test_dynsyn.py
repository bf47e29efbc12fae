"""DynSyn: k-medoids on known clusters, grouping a toy model, the action map by hand."""

import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from mjxfoot.rl.dynsyn import (
    ActionMap,
    DynSynConfig,
    Grouping,
    correlation_distance,
    group_muscles,
    k_medoids,
)

TOY = """
<mujoco>
  <option timestep="0.002"/>
  <worldbody>
    <body name="a"><joint name="ja" type="hinge" axis="0 1 0" damping="0.05" range="-1 1"/>
      <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.03"/></body>
    <body name="b" pos="1 0 0"><joint name="jb" type="hinge" axis="1 0 0" damping="0.05"
      range="-1 1"/><geom type="capsule" fromto="0 0 0 0 0.3 0" size="0.03"/></body>
  </worldbody>
  <actuator>
    <general name="a_flex1" joint="ja" gear="0.02"/>
    <general name="b_ext1" joint="jb" gear="-0.03"/>
    <general name="a_ext1" joint="ja" gear="-0.03"/>
    <general name="b_flex1" joint="jb" gear="0.02"/>
    <general name="a_flex2" joint="ja" gear="0.05"/>
    <general name="b_ext2" joint="jb" gear="-0.01"/>
    <general name="a_ext2" joint="ja" gear="-0.01"/>
    <general name="b_flex2" joint="jb" gear="0.04"/>
  </actuator>
</mujoco>
"""


def test_k_medoids_finds_separated_clusters():
    rng = np.random.default_rng(0)
    centres = np.array([[0, 0], [10, 0], [0, 10]])
    pts = np.concatenate([c + rng.normal(0, 0.5, (6, 2)) for c in centres])
    dist = np.linalg.norm(pts[:, None] - pts[None], axis=-1)
    labels, medoids, cost = k_medoids(dist, 3, seed=1)
    for block in range(3):
        assert len(set(labels[block * 6:(block + 1) * 6])) == 1
    assert len(set(labels)) == 3 and len(medoids) == 3
    assert cost == pytest.approx(dist[np.arange(18), medoids[labels]].sum())


def test_correlation_distance():
    t = np.linspace(0, 6, 200)
    x = np.stack([np.sin(t), 3 * np.sin(t) + 1, -np.sin(t), np.zeros_like(t)], axis=1)
    d = correlation_distance(x)
    np.testing.assert_allclose(d[0, 1], 0.0, atol=1e-9)  # same shape, other scale and offset
    np.testing.assert_allclose(d[0, 2], 2.0, atol=1e-9)  # antagonists
    np.testing.assert_allclose(d[0, 3], 1.0, atol=1e-9)  # a constant signal is uncorrelated


def test_toy_model_grouping_recovers_agonists(tmp_path):
    model = mujoco.MjModel.from_xml_string(TOY)
    cfg = DynSynConfig(groups=4, episodes=4, episode_s=1.0, kick_scale=2.0)
    g = group_muscles(model, np.arange(2), np.array([], int), cfg, "toy")
    sets = {frozenset(g.members(k)) for k in range(4)}
    assert sets == {frozenset({"a_flex1", "a_flex2"}), frozenset({"a_ext1", "a_ext2"}),
                    frozenset({"b_flex1", "b_flex2"}), frozenset({"b_ext1", "b_ext2"})}
    again = group_muscles(model, np.arange(2), np.array([], int), cfg, "toy")
    np.testing.assert_array_equal(g.group_of, again.group_of)  # deterministic for a seed
    g.save(tmp_path / "g.json")
    loaded = Grouping.load(tmp_path / "g.json")
    np.testing.assert_array_equal(loaded.group_of, g.group_of)
    assert loaded.settings == g.settings and loaded.muscle_names == g.muscle_names


def test_bad_grouping_file_names_the_file(tmp_path):
    bad = tmp_path / "dynsyn.json"
    bad.write_text("{not json")
    with pytest.raises(ValueError, match="dynsyn.json"):
        Grouping.load(bad)


def test_action_map_by_hand():
    grouping = Grouping(np.array([0, 1, 0]), np.array([0, 1]), ("m0", "m1", "m2"), "toy", 0.0)
    amap = ActionMap.dynsyn(grouping, DynSynConfig(max_weight=0.5, ramp_start_steps=100,
                                                   ramp_steps=100))
    assert amap.latent_size(3) == 5
    np.testing.assert_allclose([amap.amplitude(s) for s in (0, 100, 150, 200, 10_000)],
                               [0.0, 0.0, 0.25, 0.5, 0.5])
    latent = jnp.array([0.0, 0.6, 10.0, 0.0, -10.0])  # groups (0, 0.6), weight logits
    # amplitude 0: every muscle gets its group's excitation exactly
    np.testing.assert_allclose(amap(latent, 0.0), [0.0, 0.6, 0.0], atol=1e-6)
    # u_g = (0.5, 0.8); w = 1 + 0.5 tanh(z) = (1.5, 1, 0.5); u = (0.75, 0.8, 0.25) -> 2u - 1
    np.testing.assert_allclose(amap(latent, 0.5), [0.5, 0.6, -0.5], atol=1e-5)
    big = jnp.array([1.0, 1.0, 10.0, 10.0, 10.0])  # clipped at full excitation
    np.testing.assert_allclose(amap(big, 0.5), [1.0, 1.0, 1.0], atol=1e-6)
    ident = ActionMap.identity()
    assert ident.latent_size(3) == 3
    np.testing.assert_allclose(ident(jnp.array([2.0, -0.5, -3.0]), 0.0), [1.0, -0.5, -1.0])


def test_shipped_groupings_match_the_models(built):
    from mjxfoot.rl.dynsyn import SHIPPED_DIR

    for variant in ("rigid", "flex", "flex-native"):
        g = Grouping.load(SHIPPED_DIR / f"dynsyn_{variant}.json")
        m = built[variant].model
        assert g.muscle_names == tuple(m.actuator(i).name for i in range(m.nu))
        assert g.groups == 20 and len(set(g.group_of.tolist())) == 20
        # quadriceps of each leg share a group; no group mixes the two legs' knee extensors
        for side in ("r", "l"):
            quads = {g.group_of[g.muscle_names.index(f"{n}_{side}")]
                     for n in ("vaslat", "vasmed", "vasint")}
            assert len(quads) == 1
        assert g.group_of[g.muscle_names.index("vaslat_r")] != g.group_of[
            g.muscle_names.index("vaslat_l")]


def test_other_settings_are_cached_and_never_rewrite_the_shipped_grouping(built, tmp_path,
                                                                          monkeypatch):
    from mjxfoot.rl import dynsyn

    shipped = dynsyn.SHIPPED_DIR / "dynsyn_rigid.json"
    before = shipped.read_bytes()
    cfg = DynSynConfig(groups=4, episodes=2, restarts=2)
    made = dynsyn.grouping_for(built["rigid"], cfg, cache=tmp_path)
    assert made.groups == 4 and shipped.read_bytes() == before
    assert len(list(tmp_path.glob("dynsyn_rigid_*.json"))) == 1

    def no_compute(*_):
        raise AssertionError("computed again")

    monkeypatch.setattr(dynsyn, "_compute", no_compute)
    again = dynsyn.grouping_for(built["rigid"], cfg, cache=tmp_path)
    assert again.group_of.tolist() == made.group_of.tolist()
    default = dynsyn.grouping_for(built["rigid"], DynSynConfig(), cache=tmp_path)
    assert default.group_of.tolist() == Grouping.load(shipped).group_of.tolist()
    assert len(list(tmp_path.glob("*.json"))) == 1  # the shipped settings are not cached


def test_every_variant_starts_from_its_shipped_grouping(built, tmp_path, monkeypatch):
    """A from-scratch run or `bench --train` on any variant reads its grouping, never computes
    it (MuJoCo C's passive rollouts of the native foot take a minute or more)."""
    from mjxfoot.rl import dynsyn

    def no_compute(*_):
        raise AssertionError("computed")

    monkeypatch.setattr(dynsyn, "_compute", no_compute)
    for variant in ("rigid", "flex", "flex-native"):
        g = dynsyn.grouping_for(built[variant], DynSynConfig(), cache=tmp_path)
        assert g.variant == variant and g.groups == 20
