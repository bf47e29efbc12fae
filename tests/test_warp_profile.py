"""`bench --warp-profile` times MuJoCo Warp's step in Warp itself: it must be the step the env
runs through MJX (same model, buffers and result), and its trace rows must add up. On the CPU
(Warp runs its kernels here too; CUDA graphs and events are the GPU's)."""

import jax
import numpy as np
import pytest

from mjxfoot.mjx_import import mjx
from mjxfoot.model import backend
from mjxfoot.model.build import physics_model, to_mjx
from mjxfoot.tools import warp_profile as wpp

pytestmark = pytest.mark.slow

needs_warp = pytest.mark.skipif(not backend.warp_installed(),
                                reason="warp-lang not installed (pip install 'mjxfoot[warp]')")
WORLDS, STEPS = 2, 2


def test_trace_rows_nest_and_average_per_step():
    trace = {"forward": ((4.0, 6.0), {"solve": ((3.0, 5.0), {}), "collision": ((1.0, 0.5), {})}),
             "euler": ((0.4, 0.6), {})}
    rows = wpp.flatten_trace(trace, steps=2)
    assert [r["name"] for r in rows] == ["forward", "forward/solve", "forward/collision", "euler"]
    assert [r["depth"] for r in rows] == [0, 1, 1, 0]
    assert [r["ms_per_step"] for r in rows] == [5.0, 4.0, 0.75, 0.5]
    assert all(r["calls_per_step"] == 1.0 for r in rows)


@needs_warp
def test_profiled_step_is_the_envs_warp_step(built):
    """The step `graph_rate` times, from the keyframe, equals `mjx.step` through MJX's warp
    backend on the same MjModel and buffers: the profile measures what the env runs."""
    flex = built["flex"]
    m, d = wpp.warp_batch(flex, WORLDS, settle=0)
    qpos0, ctrl = d.qpos.numpy().copy(), d.ctrl.numpy().copy()
    rate = wpp.graph_rate(m, d, STEPS)
    assert rate["finite"] and rate["steps_per_s"] > 0 and rate["worlds"] == WORLDS
    contacts, rows = backend.per_world_sizes(physics_model(flex, "warp"))
    assert rate["njmax"] == backend.ROW_MARGIN * rows
    assert 0 < rate["mean_rows"] <= rows  # the JAX backend's rows bound what a world uses

    mx = to_mjx(flex, "warp")
    template = backend.make_data(physics_model(flex, "warp"), "warp", WORLDS)
    dx = jax.vmap(lambda q, c: template.replace(qpos=q, ctrl=c))(qpos0, ctrl)
    step = jax.vmap(lambda x: mjx.step(mx, x))
    dx = jax.jit(lambda x: jax.lax.fori_loop(0, STEPS + 1, lambda _, y: step(y), x))(dx)
    assert not np.allclose(d.qpos.numpy(), qpos0, atol=1e-4)  # it moved
    np.testing.assert_allclose(d.qpos.numpy(), np.asarray(dx.qpos), atol=2e-4)


@needs_warp
def test_row_margin_sizes_the_row_buffer(built):
    m, d = wpp.warp_batch(built["rigid"], WORLDS, settle=0, row_margin=1.0)
    _, rows = backend.per_world_sizes(physics_model(built["rigid"], "warp"))
    assert d.njmax == rows


@needs_warp
def test_profile_on_a_cpu_times_launches_and_names_what_needs_a_gpu(model_dir):
    saved = []
    out = wpp.run_warp_profile("rigid", (WORLDS,), 1, ("graph", "events", "bridge"),
                               saved.append)
    assert [(r["conditional"], r["graph"]) for r in out["graph"]] == [(False, False)] * 2
    assert all(r["finite"] for r in out["graph"])
    assert "needs a GPU" in out["events"][0]["error"]
    bridge = {r["mode"]: r for r in out["bridge"]}
    assert set(bridge) == set(wpp.BRIDGE_MODES)
    assert "not supported for JAX CPU" in bridge["WARP"]["error"]  # Warp's own graphs: CUDA
    assert bridge["JAX"]["finite"] and bridge["JAX"]["steps_per_s"] > 0  # MJX's CPU default
    assert saved and saved[-1] is out


def test_the_cli_profiles_flex_native_without_an_impl(monkeypatch):
    """`bench --warp-profile --variants flex-native` steps MuJoCo Warp itself: the JAX backend's
    refusal of flex-native (bench's default --impl) must not stop it."""
    from mjxfoot import cli

    calls = []
    monkeypatch.setattr(wpp, "run_warp_profile", lambda *a, **k: calls.append(a) or {})
    args = cli.parser().parse_args(["bench", "--warp-profile", "--variants", "flex-native",
                                    "--worlds", "2", "--steps", "1"])
    args.fn(args)
    assert calls and calls[0][:3] == ("flex-native", (2,), 1)
