"""`mjxfoot analyze`: roll out a policy (or the reference) per variant, write metrics, figures
and a side-by-side report."""

from __future__ import annotations

import dataclasses
import datetime
import platform
from pathlib import Path

import numpy as np

from mjxfoot.analysis import human, plots, report
from mjxfoot.analysis.contact import contact_elements
from mjxfoot.analysis.metrics import analyze_episodes
from mjxfoot.config_io import save_json
from mjxfoot.errors import MjxfootError

REFERENCE = "reference"  # --policy reference: playback of the reference clip
HEADLINE = ("gait_cycles_right", "falls", "contact_points_engaged", "peak_grf_N",
            "forward_speed_mps", "kinetic_energy_J", "zmp_margin_m")


def policies_for(policy_arg: str, variants: list[str]) -> dict[str, str]:
    """Each variant's policy: one path for all, or `variant=path` pairs (the paper's comparison
    is stage 1 on `rigid` beside stage 2 on `flex`: `rigid=stage1.npz,flex=stage2.npz`)."""
    if "=" not in policy_arg:
        return {v: policy_arg for v in variants}
    pairs = dict(p.split("=", 1) for p in policy_arg.split(",") if p)
    unknown, missing = sorted(set(pairs) - set(variants)), [v for v in variants if v not in pairs]
    if unknown or missing or not all(pairs.values()):
        raise MjxfootError(
            f"--policy {policy_arg!r}: give one policy for every variant in {variants} "
            f"(unmatched: {unknown}, without a policy: {missing}), e.g. "
            f"--policy {','.join(f'{v}=PATH' for v in variants)}, or one path for all")
    return {v: pairs[v] for v in variants}


def choose_engine(engine: str, variant: str) -> str:
    """`auto`: MJX on a GPU, MuJoCo C on a CPU (MJX's flex foot is slow there); flex-native
    runs in MJX through MuJoCo Warp only."""
    import jax

    from mjxfoot.model.backend import warp_installed

    if variant == "flex-native" and engine == "mjx" and not warp_installed():
        raise MjxfootError("--variant flex-native --engine mjx needs MuJoCo Warp (MJX's JAX "
                           "backend has no flex): pip install 'mjxfoot[warp]', or --engine c")
    if engine != "auto":
        return engine
    gpu = jax.default_backend() == "gpu"
    return "mjx" if gpu and (variant != "flex-native" or warp_installed()) else "c"


def episodes_for(policy, variant: str, engine: str, episodes: int, steps: int | None,
                 seed: int, stride: int, model_dir=None, progress=None,
                 foot: tuple[str, ...] = (), clip: str | None = None):
    """(env, episodes) of one variant; `foot`: `env.foot` entries for the deformable foot;
    `clip`: the clip the reference playback (policy None) plays, default `EnvConfig.clip`."""
    from mjxfoot.analysis import rollouts
    from mjxfoot.rollout.c import c_env

    if policy is None:
        from mjxfoot.envs.config import EnvConfig

        cfg = EnvConfig(variant=variant, foot=tuple(foot))
        env = c_env(dataclasses.replace(cfg, clip=clip) if clip else cfg, model_dir)
        steps = steps or env.config.episode_steps
        return env, rollouts.reference_episodes(env, episodes, steps, seed, stride, progress)
    from mjxfoot.rollout.batched import policy_env

    if engine == "c":
        env = policy_env(policy, variant, model_dir, impl="c", foot=foot)
        steps = steps or env.config.episode_steps
        return env, rollouts.policy_episodes_c(env, policy, episodes, steps, seed, stride,
                                               progress)
    return rollouts.mjx_episodes(policy, variant, episodes, steps, seed, stride, model_dir,
                                 progress, foot)


def _joined(parts: list[dict]) -> dict:
    """`human.stance_curves` results of several feet or episodes as one."""
    return {"curves": np.concatenate([np.zeros((0, 101))] + [p["curves"] for p in parts]),
            "stance_fraction": np.concatenate([np.zeros(0)]
                                              + [p["stance_fraction"] for p in parts])}


def _sim_stances(metrics: dict, episodes_by: dict) -> dict:
    """Per variant and foot ("r", "l"): stance curves (body weights) and stance fractions."""
    out = {}
    for v, (_, eps) in episodes_by.items():
        bw = metrics[v]["body_mass_kg"] * 9.81
        out[v] = {side: _joined([human.stance_curves(e["grf"][:, s], e.dt, bw) for e in eps])
                  for s, side in enumerate(("r", "l"))}
    return out


def _human(both_feet: dict, mot: str, columns, subject_mass) -> tuple[dict, dict]:
    """(per variant: both feet (`both_feet`) against the plates' both feet, with the targets
    met; the plates' stance curves per foot)."""
    plates = human.load_force_plates(mot, columns)
    bw = subject_mass * 9.81 if subject_mass else human.body_weight_from_plates(plates)
    h = {s: human.stance_curves(plates.vertical[s], plates.dt, bw) for s in ("r", "l")}
    h_both, out = _joined(list(h.values())), {}
    for v, sim in both_feet.items():
        out[v] = human.compare_stance(sim, h_both)
        out[v]["targets"] = human.check_targets(out[v])
    return out, h


def _figures(out: Path, all_curves: dict, elements_by: dict) -> dict:
    figs = {}
    for v, curves in all_curves.items():
        if "elements" not in curves:
            continue
        figs[f"GRF heatmap, {v}"] = plots.grf_heatmap(curves, out / f"grf_heatmap_{v}.png")
        figs[f"plantar contact map, {v}"] = plots.contact_map(curves, out / f"contact_map_{v}.png")
        el = elements_by[v]
        if "strain" in curves:
            figs[f"edge strain, {v}"] = plots.strain_map(curves, el.edges, el.rest_vertices,
                                                         out / f"strain_{v}.png")
    for key, ylabel, title in [
        ("grf", "vertical GRF (N)", "vertical GRF per foot"),
        ("heel", "normal force (N)", "heel force"), ("forefoot", "normal force (N)",
                                                     "forefoot force"),
        ("engaged", "contact points", "engaged contact points per foot"),
        ("kinetic", "energy (J)", "kinetic energy"), ("potential", "energy (J)",
                                                      "potential energy"),
        ("speed", "m/s", "forward velocity of the centre of mass")]:
        figs[title] = plots.overlay(all_curves, key, ylabel, title, out / f"{key}.png",
                                    ref_key="speed_ref" if key == "speed" else None)
    figs["ZMP margin"] = plots.zmp_trace(all_curves, out / "zmp_margin.png")
    figs["joint angles vs reference"] = plots.joints(all_curves, out / "joints.png")
    if any("tracking_q" in curves for curves in all_curves.values()):
        figs["joint angles over the reference phase"] = plots.tracking(all_curves,
                                                                       out / "tracking.png")
    return figs


def finite_or_none(x):
    """NaN (no value: too few cycles, no contact) -> null, for standard JSON."""
    if isinstance(x, dict):
        return {k: finite_or_none(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [finite_or_none(v) for v in x]
    if isinstance(x, float | np.floating) and not np.isfinite(x):
        return None
    return x


def analyze(policy_path: str, variants: list[str], out_dir: str, episodes: int = 12,
            steps: int | None = None, engine: str = "auto", seed: int = 0, stride: int = 2,
            mot: str | None = None, mot_columns: dict | None = None,
            subject_mass: float | None = None, plantar: str | None = None, model_dir=None,
            progress=None, foot: tuple[str, ...] = (), clip: str | None = None) -> dict:
    """Write metrics.json, curves_<variant>.npz, figures and report.md under `out_dir`.
    `policy_path`: one for every variant, or `variant=path` pairs (`policies_for`); `foot`:
    the deformable foot's parameters changed (`env.foot` entries) for every variant; `clip`:
    what `--policy reference` plays back (a policy tracks the clip it was trained on)."""
    from mjxfoot.policy import NumpyPolicy

    paths = policies_for(policy_path, variants)
    if clip and REFERENCE not in paths.values():
        raise MjxfootError("--clip is the clip --policy reference plays back; a policy "
                           "tracks the clip it was trained on")
    loaded = {p: None if p == REFERENCE else NumpyPolicy.load(p) for p in set(paths.values())}
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    metrics, all_curves, episodes_by, elements_by, engines = {}, {}, {}, {}, {}
    for v in variants:
        engines[v] = choose_engine(engine, v)
        env, eps = episodes_for(loaded[paths[v]], v, engines[v], episodes, steps, seed, stride,
                                model_dir, progress, foot, clip)
        elements_by[v] = contact_elements(env.built)
        metrics[v], all_curves[v] = analyze_episodes(env, eps, elements_by[v])
        episodes_by[v] = (env, eps)
        np.savez_compressed(out / f"curves_{v}.npz", **all_curves[v])
    figs = _figures(out, all_curves, elements_by)
    sims = _sim_stances(metrics, episodes_by)
    both_feet = {v: _joined(list(sim.values())) for v, sim in sims.items()}
    figs["vertical GRF over stance"] = plots.stance_grf(
        {v: x["curves"] for v, x in both_feet.items()}, out / "stance_grf.png")
    if mot:
        metrics["human"], h = _human(both_feet, mot, mot_columns, subject_mass)
        figs["stance GRF vs force plates, each foot"] = plots.stance_grf_feet(
            {v: {s: x["curves"] for s, x in sim.items()} for v, sim in sims.items()},
            {s: x["curves"] for s, x in h.items()}, out / "human_grf.png")
    if plantar:
        ref = human.load_plantar_summary(plantar)
        for v in variants:
            bw = metrics[v]["body_mass_kg"] * 9.81
            metrics[v]["plantar_vs_human"] = {
                "heel_peak_bw": metrics[v].get("heel_force_early_N", {}).get("mean", np.nan) / bw,
                "forefoot_peak_bw": metrics[v].get("forefoot_peak_N", {}).get("mean", np.nan) / bw,
                **{f"human_{k}": x for k, x in ref.items()}}
    first = next(iter(episodes_by.values()))[1]
    info = {"policy": policy_path if "=" not in policy_path else paths,
            "engines": engines, "episodes": episodes, "foot": list(foot),
            **({"clip": clip} if clip else {}),
            "steps": steps or next(iter(episodes_by.values()))[0].config.episode_steps,
            "sample_hz": 1.0 / first[0].dt if first else 0.0,
            "machine": f"{platform.machine()} {platform.node()}",
            "date": datetime.date.today().isoformat()}
    save_json(finite_or_none({"info": info, **metrics}), out / "metrics.json")
    (out / "report.md").write_text(report.markdown(metrics, figs, info))
    return {"out": str(out), "info": info, **metrics}
