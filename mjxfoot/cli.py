"""Command line: `mjxfoot train | eval | analyze | retarget | validate-flex | validate-mjx |
validate-tendons | validate-solver | bench | foot-mesh | build | ...` (`mjxfoot --help`)."""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import signal
import sys
import warnings
from pathlib import Path

from mjxfoot.errors import MjxfootError


def _write(result: dict, out: str | None) -> None:
    if out:
        _write_quiet(result, out)
    print(json.dumps(result, indent=2))


def _action_argument(s) -> None:
    from mjxfoot.policy import ACTIONS  # numpy only; the parser stays free of jax

    s.add_argument("--action", choices=ACTIONS, default=None,
                   help="the deterministic action: the expected excitation under the policy's "
                   "noise (the default) or the mean latent's (docs/training.md)")


def cmd_foot_mesh(args) -> dict:
    from mjxfoot.model import foot_mesh as fm

    paths = {}
    for side in ("r", "l"):
        mesh = fm.generate_foot_mesh(side)
        paths[side] = str(fm.save_obj(mesh, Path(args.out_dir) / f"foot_{side}.obj"))
    return {"written": paths, "vertices": fm.N_VERTICES, "triangles": fm.N_TRIANGLES}


def cmd_build(args) -> dict:
    from mjxfoot.model.build import build

    built = build(args.variant, model_dir=args.model_dir)
    m = built.model
    if args.xml:
        import mujoco

        mujoco.mj_saveLastXML(args.xml, m)
    return {"variant": args.variant, "nq": m.nq, "nv": m.nv, "nu": m.nu, "ntendon": m.ntendon,
            "neq": m.neq, "flex_dofs": len(built.flex_qvel),
            "skeletal_dofs": len(built.skeletal_qvel)}


def cmd_validate_flex(args) -> dict:
    from mjxfoot.config_io import override
    from mjxfoot.model.build import FOOT_MESH_FILE, MESH_DIR, foot_meshes
    from mjxfoot.model.foot_params import FlexMjxParams
    from mjxfoot.model.musculoskeletal import SolverOptions
    from mjxfoot.validate.flex_fidelity import compare
    from mjxfoot.validate.foot_rig import RIG_SOLVER

    flex = FlexMjxParams()
    for assignment in args.set:
        flex = override(flex, assignment)
    solver = SolverOptions() if args.solver else RIG_SOLVER
    for assignment in args.solver:
        solver = override(solver, assignment)
    mesh = foot_meshes()["r"]
    report = compare(mesh, (MESH_DIR / FOOT_MESH_FILE.format(side="r")).resolve(), flex=flex,
                     solver=solver)
    if args.mjx_steps:
        from mjxfoot.jax_setup import setup_jax
        from mjxfoot.validate.flex_fidelity import mjx_vs_c_rig

        setup_jax()
        # MuJoCo Warp also steps MuJoCo's own flex foot: each rig against itself in MuJoCo C
        variants = ("flex", "flex-native") if args.impl == "warp" else ("flex",)
        report["mjx_vs_c"] = {v: mjx_vs_c_rig(mesh, steps=args.mjx_steps, flex=flex,
                                              solver=solver, variant=v, impl=args.impl)
                              for v in variants}
    return report


def cmd_validate_mjx(args) -> dict:
    from mjxfoot.jax_setup import setup_jax
    from mjxfoot.model.build import build
    from mjxfoot.validate.mjx_parity import rollout_report, tendon_report

    setup_jax()
    _check_mjx_variants(args.variants, args.impl)
    out = {}
    for variant in args.variants.split(","):
        built = build(variant, model_dir=args.model_dir)
        for impl in args.impl.split(","):
            out[f"{variant}/{impl}"] = {
                "tendons": tendon_report(built.mjx_model, args.poses, impl=impl),
                "rollout": rollout_report(built.mjx_model, args.steps, impl=impl)}
    return out


def cmd_validate_tendons(args) -> dict:
    import numpy as np

    from mjxfoot.model.build import build
    from mjxfoot.retarget.clip import load_clip
    from mjxfoot.validate.tendon_paths import tendon_path_report

    built = build("rigid", model_dir=args.model_dir)  # the tendons are the same in every variant
    clip = load_clip(args.clip, built.skeletal_joint_names)
    gait = np.repeat(built.mjx_model.key_qpos[:1], len(clip.qpos), axis=0)
    gait[:, built.skeletal_qpos] = clip.qpos
    out = tendon_path_report(built.mjx_model, gait, args.poses, args.samples, args.seed)
    out["clip"], out["all_pass"] = str(args.clip), out["pass"]
    return out


def cmd_validate_solver(args) -> dict:
    from mjxfoot.model.build import build
    from mjxfoot.validate.solver_fidelity import MODEL_SETTING, solver_report

    out = {}
    for variant in args.variants.split(","):
        out[variant] = solver_report(build(variant, model_dir=args.model_dir).mjx_model,
                                     steps=args.steps, seed=args.seed)
    # the exit code judges the model's own setting; the others are candidates, failing is news
    out["all_pass"] = all(r["settings"][MODEL_SETTING]["holds"] for r in out.values())
    return out


def _check_mjx_variants(variants: str, impls: str = "jax") -> None:
    """Up front, before minutes of MuJoCo C timing: every --variants entry must run on every
    --impl backend."""
    from mjxfoot.model.build import IMPL_VARIANTS, VARIANTS

    for impl in impls.split(","):
        ok = IMPL_VARIANTS.get(impl, ())
        bad = [v for v in variants.split(",") if v not in ok]
        if bad:
            raise MjxfootError(
                f"--variants {variants} --impl {impl}: {', '.join(bad)} "
                + (f"is not a variant ({', '.join(VARIANTS)})" if set(bad) - set(VARIANTS)
                   else f"cannot run on {impl} (it runs {', '.join(ok)}); flex-native runs in "
                   "MuJoCo Warp: --impl warp"))


def cmd_bench(args) -> dict:
    from mjxfoot.jax_setup import setup_jax
    from mjxfoot.tools.bench import machine_info, run_bench

    setup_jax()
    # the Warp profile steps MuJoCo Warp itself, whatever --impl says
    _check_mjx_variants(args.variants, "warp" if args.warp_profile else args.impl)
    worlds = tuple(int(w) for w in args.worlds.split(","))
    head = machine_info()
    save = (lambda r: _write_quiet({**head, **r}, args.out)) if args.out else (lambda r: None)
    if args.sweep:
        from mjxfoot.tools.bench import sweep_steps_per_second

        rows = []
        for impl in args.impl.split(","):
            for k in (int(x) for x in args.sweep.split(",")):
                try:
                    rows.append(sweep_steps_per_second(
                        args.variants.split(",")[0], args.learners.split(",")[0], k, worlds[0],
                        args.steps, args.preset, impl=impl))
                except Exception as err:  # out of device memory ends the scan: the answer
                    rows.append({"impl": impl, "members": k,
                                 "error": f"{type(err).__name__}: {str(err)[:300]}"})
                    save({"sweep": rows})
                    break
                save({"sweep": rows})
        return {**head, "sweep": rows}
    if args.train:
        from mjxfoot.tools.bench import train_steps_per_second

        rows = []
        for learner in args.learners.split(","):
            for variant in args.variants.split(","):
                for impl in args.impl.split(","):
                    for n in worlds:
                        for k in (int(x) for x in args.devices.split(",")):
                            rows.append(train_steps_per_second(
                                variant, learner, n * k, args.steps, args.preset, devices=k,
                                impl=impl))
                            save({"train": rows})
        return {**head, "train": rows}
    if args.warp_profile:
        # Warp allocates beside JAX here: JAX must not take 75 % of the card up front
        os.environ.setdefault("XLA_PYTHON_CLIENT_PREALLOCATE", "false")
        from mjxfoot.tools.warp_profile import run_warp_profile

        margins = tuple(float(x) for x in args.row_margins.split(",")) if args.row_margins else ()
        return run_warp_profile(args.variants.split(",")[0], worlds, args.steps,
                                tuple(args.warp_parts.split(",")), save, args.flex_edges,
                                margins)
    if args.profile:
        return _bench_profile(args, worlds, save)
    if args.env:
        from mjxfoot.tools.bench import env_steps_per_second

        rows = []
        for variant in args.variants.split(","):
            for impl in args.impl.split(","):
                for n in worlds:
                    rows.append(env_steps_per_second(variant, n, args.steps, impl=impl))
                    save({"env": rows})
        return {**head, "env": rows}
    return run_bench(worlds, args.steps, args.c_seconds, tuple(args.variants.split(",")), save,
                     impls=tuple(args.impl.split(",")))


def _bench_profile(args, worlds: tuple[int, ...], save) -> dict:
    """Per-stage step times at each world count, then the solver-settings scan and the cost scan
    at the first."""
    from mjxfoot.model.build import build
    from mjxfoot.tools import step_profile as sp

    parts = args.profile_parts.split(",")
    settings = [sp.DEFAULT_SETTINGS[int(i)] for i in args.settings.split(",")] if args.settings \
        else sp.DEFAULT_SETTINGS
    result = {"stages": [], "env": [], "settings": {}, "costs": {}}
    for variant in args.variants.split(","):
        built = build(variant) if "stages" in parts else None
        for n in worlds:
            if built is not None:
                result["stages"].append(sp.stage_times(built, n))
                save(result)
            if "env" in parts:
                for impl in args.impl.split(","):
                    result["env"].append(sp.env_times(variant, n, impl=impl))
                    save(result)
    scans = {"settings": lambda variant, impl, keep: sp.settings_times(
                 variant, worlds[0], args.steps, settings, save=keep, impl=impl),
             "costs": lambda variant, impl, keep: sp.cost_times(
                 variant, worlds[0], args.steps, save=keep, impl=impl)}
    for part, scan in scans.items():
        for variant in args.variants.split(",") if part in parts else ():
            for impl in args.impl.split(","):
                def keep(rows, table=result[part], key=f"{variant}/{impl}"):
                    table[key] = rows
                    save(result)
                scan(variant, impl, keep)
    return result


def _write_quiet(result: dict, out: str) -> None:
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(out + ".tmp")
    tmp.write_text(json.dumps(result, indent=2) + "\n")
    tmp.replace(out)


def cmd_retarget(args) -> dict:
    from mjxfoot.jax_setup import setup_jax
    from mjxfoot.retarget import pipeline as pl
    from mjxfoot.retarget.clip import save_clip

    setup_jax()
    proc = pl.Processing(cutoff_hz=args.cutoff, one_cycle=args.one_cycle, loop=args.loop,
                         treadmill=args.treadmill)
    if args.format == "qpos":
        clip, report = pl.retarget_qpos(args.input, proc, args.model_dir, args.source_model,
                                        args.fps)
    elif args.format == "mot":
        clip, report = pl.retarget_mot(args.input, proc, args.model_dir, args.convention)
    else:
        from mjxfoot.retarget import markers, sources

        if args.format == "trc":
            traj, corr = sources.read_trc(args.input, args.up), markers.opensim_markers
        else:
            traj, corr = sources.read_smpl_joints(args.input, args.up, args.fps), \
                markers.smpl_keypoints
        clip, report = pl.retarget_points_file(traj, corr, proc, args.model_dir)
    if args.note:
        clip = dataclasses.replace(clip, source=f"{clip.source}; {args.note}")
    save_clip(clip, args.clip)
    report.pop("residual_per_frame_mm", None)
    _warn_scuffs(report["swing_clearance"], args.clip)
    return {"clip": str(args.clip), "source": clip.source, **report}


def _warn_scuffs(clearance: dict, name) -> None:
    """Print `clearance.scuff_warnings` of a swing-clearance report to stderr."""
    from mjxfoot.retarget.clearance import scuff_warnings

    for line in scuff_warnings(clearance, str(name)):
        print(f"warning: {line}", file=sys.stderr)


def cmd_train(args) -> dict:
    from mjxfoot import config_io
    from mjxfoot.jax_setup import setup_jax
    from mjxfoot.rl import loop, sharding
    from mjxfoot.rl.config import resolve

    sharding.initialize()  # a multi-host run joins its coordinator before touching a device
    setup_jax()
    if args.preset == "auto":
        import jax

        args.preset = "paper" if jax.default_backend() == "gpu" else "tiny"
        if not args.resume:  # a resumed run keeps its own config.json
            print(f"mjxfoot train: preset {args.preset} ({jax.default_backend()} backend)",
                  file=sys.stderr)
    if args.recipe not in (None, "none"):
        return _train_recipe(args)
    run_dir = Path(args.run_dir or f"runs/{args.stage}-{args.learner or 'ppo'}-{args.preset}")
    saved = config_io.load_json(run_dir / "config.json") if args.resume else None
    cfg = resolve(args.preset, args.stage, args.learner, tuple(args.set), saved,
                  loop.RESUMABLE_OVERRIDES)
    run = loop.prepare(cfg, run_dir, resume=args.resume, init_from=args.init_from,
                       model_dir=args.model_dir)
    metrics = loop.train(run, max_iterations=args.max_iterations, progress=not args.no_progress,
                         max_seconds=None if args.max_minutes is None else 60 * args.max_minutes)
    _say_what_tiny_is(args.preset)
    return {"run_dir": str(run_dir), "env_steps": run.env_steps,
            "iterations": int(run.ts.iteration), "train_wall_s": round(run.wall_s, 1),
            "policy": str(run_dir / "policy.npz"), "stopped_by": run.stopped_by, "last": metrics}


def _train_recipe(args) -> dict:
    """`mjxfoot train --recipe NAME`: the recipe's chain of runs (mjxfoot.rl.recipe)."""
    from mjxfoot.config_io import ConfigError
    from mjxfoot.rl import recipe

    stage = recipe.get(args.recipe).stage
    if args.stage not in (None, *recipe.STAGE_VARIANTS[stage]):
        raise ConfigError(f"--recipe {args.recipe} trains stage {stage} "
                          f"({', '.join(recipe.STAGE_VARIANTS[stage])}), not --stage "
                          f"{args.stage}")
    out = recipe.run(args.recipe, args.preset, args.run_dir or f"runs/{args.recipe}-"
                     f"{args.preset}", learner=args.learner, resume=args.resume,
                     variant=args.stage,
                     overrides=tuple(args.set), init_from=args.init_from,
                     model_dir=args.model_dir, progress=not args.no_progress,
                     max_iterations=args.max_iterations,
                     max_seconds=None if args.max_minutes is None else 60 * args.max_minutes)
    out["stopped_by"] = next((p["stopped_by"] for p in out["phases"].values()
                              if p.get("stopped_by")), None)
    if not out["finished"] and not out["stopped_by"]:
        print(f"mjxfoot train: recipe {args.recipe} stopped with {out['done']} done; the same "
              "command with --resume goes on", file=sys.stderr)
    _say_what_tiny_is(args.preset)
    return out


def _say_what_tiny_is(preset: str) -> None:
    if preset == "tiny":
        print("mjxfoot train: a tiny run proves the pipeline (env, learner, checkpoints, export) "
              "in minutes; it does not walk (eval/fall_rate near 1 is expected). Walking "
              "policies: models/policies/ (mjxfoot eval --policy "
              "models/policies/stage1_rigid.npz), or --preset paper on a GPU", file=sys.stderr)


def cmd_eval(args) -> dict:
    from mjxfoot.jax_setup import setup_jax
    from mjxfoot.policy import NumpyPolicy
    from mjxfoot.rollout.batched import evaluate_policy

    setup_jax()
    policy = NumpyPolicy.load(args.policy)
    return {"policy": str(args.policy), **evaluate_policy(policy, args.variant, args.worlds,
                                                          args.steps, args.seed, args.model_dir,
                                                          args.action, args.impl,
                                                          args.score_clip, args.flex_edges)}


def cmd_policy_clip(args) -> dict:
    from mjxfoot.jax_setup import setup_jax
    from mjxfoot.policy import NumpyPolicy
    from mjxfoot.retarget.clip import save_clip
    from mjxfoot.rollout.policy_clip import record_policy_clip

    setup_jax()
    policy = NumpyPolicy.load(args.policy)
    source = (f"phase-averaged rollout of {args.policy} ({args.episodes} episodes, seed "
              f"{args.seed}, settle {args.settle_s} s)")
    clip, stats = record_policy_clip(policy, args.variant, args.episodes, args.steps, args.seed,
                                     args.settle_s, args.model_dir, source)
    _warn_scuffs(stats["swing_clearance"], args.clip)
    _warn_scuffs(stats["swing_clearance_flex"], f"{args.clip} on the flex foot's vertex spheres")
    return {"policy": str(args.policy), "clip": str(save_clip(clip, args.clip)), **stats}


def cmd_lift_clip(args) -> dict:
    from mjxfoot.model.build import build
    from mjxfoot.retarget import clearance as cl
    from mjxfoot.retarget.clip import load_clip, save_clip

    model = build(args.variant, model_dir=args.model_dir).model
    contact = args.variant != "rigid"
    clip = load_clip(args.input, [model.joint(j).name for j in range(model.njnt)])
    loop = not args.open
    before = cl.clearance(model, clip, loop, contact)
    lifted, change = cl.lift(model, clip, args.mm, loop, args.edge, args.smooth, contact)
    lifted = dataclasses.replace(lifted, source=(
        f"{clip.source}; swing feet lifted to {args.mm} mm over the {args.variant} foot's "
        f"contact geometry (mjxfoot lift-clip, edge {args.edge}, smooth {args.smooth})"))
    after = cl.clearance(model, lifted, loop, contact)
    _warn_scuffs(after, args.clip)
    return {"clip": str(save_clip(lifted, args.clip)), "from": str(args.input),
            "variant": args.variant, "min_mm": args.mm, "edge": args.edge,
            "smooth": args.smooth, **cl.change_summary(change, loop),
            "swing_clearance_before": before, "swing_clearance": after}


def cmd_curves(args) -> dict:
    from mjxfoot.rl.curves import last_eval, load_runs, plot_curves

    labels = args.labels.split(",") if args.labels else [Path(r).name for r in args.runs]
    if len(labels) != len(args.runs):
        raise ValueError(f"--labels: {len(labels)} labels for {len(args.runs)} runs")
    runs = {}  # a recipe's folder gives one line per phase
    for label, r in zip(labels, args.runs, strict=True):
        runs |= load_runs(r, label)
    path = plot_curves(runs, args.png)
    return {"png": str(path), **{label: last_eval(rows) for label, rows in runs.items()}}


def cmd_doctor(args) -> dict:
    from mjxfoot.tools.doctor import run

    return run(args.model_dir)


def cmd_play(args) -> dict:
    from mjxfoot.policy import NumpyPolicy
    from mjxfoot.rollout.c import play

    policy = NumpyPolicy.load(args.policy)
    return {"policy": str(args.policy), **play(policy, args.variant, args.episodes, args.steps,
                                               args.seed, args.model_dir, args.action)}


def cmd_render(args) -> dict:
    from mjxfoot.analysis.render import View, render, use_headless_gl

    use_headless_gl()
    view = View(width=args.width, height=args.height, contacts=not args.no_contacts,
                plantar=not args.no_plantar, filmstrip_frames=args.filmstrip_frames)
    return render(args.policy, args.variant, args.video, args.seconds, args.fps, args.seed, view,
                  args.model_dir)


def cmd_touch_clip(args) -> dict:
    from mjxfoot.model.build import build
    from mjxfoot.retarget import clearance as cl
    from mjxfoot.retarget import stance as st
    from mjxfoot.retarget.clip import load_clip, save_clip, validate_clip

    if (args.mm is not None and args.mm <= 0) or not 0 <= args.edge < 0.5:
        raise ValueError(f"--mm {args.mm} --edge {args.edge}: give a height above 0 mm and an "
                         "edge from 0 to under 0.5")
    if args.root_offset_mm is not None and not abs(args.root_offset_mm) <= 100.0:
        raise ValueError(f"--root-offset-mm {args.root_offset_mm}: give a root-height change "
                         "within 100 mm (negative lowers the clip)")
    if (args.mot is None) != (args.start_s is None):
        raise ValueError("--mot and --start-s go together: the force plates and the trial time "
                         "of the clip's first frame (neither: stance from the clip's kinematics)")
    plates = _touch_plates(args)  # bad input before the build
    clip = load_clip(args.input)
    model = build(args.variant, model_dir=args.model_dir).model
    contact, loop = args.variant != "rigid", not args.open
    validate_clip(clip, str(args.input), [model.joint(j).name for j in range(model.njnt)])
    stance, force = (_plate_mask(plates, clip, args.start_s) if plates
                     else (st.kinematic_stance(model, clip, loop), None))
    offset = (st.root_offset(model, clip, stance, contact) if args.root_offset_mm is None
              else args.root_offset_mm / 1000.0)
    touched, change = st.touch(model, clip, stance, loop, args.smooth, contact, args.mm,
                               args.edge, offset)
    over = (f"{args.mot}'s stances from {args.start_s} s" if plates else
            "the kinematic stances (Zeni et al. 2008)")
    swing = f", {args.mm} mm up in their swings (edge {args.edge})" if args.mm else ""
    touched = dataclasses.replace(touched, source=(
        f"{clip.source}; root {offset * 1000.0:+.1f} mm, feet held on the floor over {over}"
        f"{swing} on the {args.variant} foot's contact geometry (mjxfoot touch-clip, smooth "
        f"{args.smooth})"))
    report = st.touch_report(model, clip, touched, stance, loop, contact, args.edge, force)
    for side, mm in report["mask_swing_min_mm"].items():
        if mm is not None and mm < cl.SCUFF_MM:
            print(f"warning: {args.clip}: the {'right' if side == 'r' else 'left'} foot passes "
                  f"{mm:.1f} mm over the floor in the mask's swing (healthy toe clearance: "
                  "about 10-20 mm); a simulated foot scuffs there: give --mm 15", file=sys.stderr)
    return {"clip": str(save_clip(touched, args.clip)), "from": str(args.input),
            "variant": args.variant, "stance": "plates" if plates else "kinematic",
            "mot": None if args.mot is None else str(args.mot), "start_s": args.start_s,
            "min_mm": args.mm, "edge": args.edge, "smooth": args.smooth,
            "root_offset_mm": round(offset * 1000.0, 2),
            **cl.change_summary(change, loop), **report}


def _touch_plates(args):
    """(plates, body weight N, per-side stance on the plates' samples) of touch-clip's --mot."""
    if args.mot is None:
        return None
    from mjxfoot.analysis.events import gait_events
    from mjxfoot.analysis.human import body_weight_from_plates, load_force_plates

    plates = load_force_plates(args.mot, _columns(args.mot_columns))
    weight = body_weight_from_plates(plates)
    return plates, weight, {s: gait_events(plates.vertical[s], plates.dt, weight).stance
                            for s in plates.vertical}


def _plate_mask(plates, clip, start_s: float):
    """The plates' stance mask [T, 2] and total vertical force [T] (BW) on the clip's frames."""
    from mjxfoot.retarget import stance as st

    data, weight, on = plates
    try:
        stance = st.plate_stance(data.time, on, start_s, len(clip.qpos), clip.fps)
    except ValueError as err:
        raise ValueError(f"--start-s {start_s}: {err}; give the trial time of the clip's "
                         "first frame") from None
    return stance, st.plate_force(data.time, data.vertical, weight, start_s, len(clip.qpos),
                                  clip.fps)


def _columns(text: str | None) -> dict | None:
    if not text:
        return None
    try:
        return dict(part.split("=", 1) for part in text.split(","))
    except ValueError:
        raise ValueError(f"--mot-columns {text!r}: write r=COLUMN,l=COLUMN") from None


def cmd_analyze(args) -> dict:
    from tqdm import tqdm

    from mjxfoot.analysis.analyze import HEADLINE, analyze, finite_or_none
    from mjxfoot.jax_setup import setup_jax

    setup_jax()
    variants = [v for v in args.variant.split(",") if v]
    with tqdm(total=args.episodes * len(variants), desc="analyze episodes", unit="ep",
              disable=args.no_progress) as bar:
        result = analyze(args.policy, variants, args.out_dir, args.episodes, args.steps,
                         args.engine, args.seed, args.stride, args.mot, _columns(args.mot_columns),
                         args.subject_mass, args.plantar, args.model_dir, progress=bar.update,
                         foot=tuple(x for part in args.foot for x in part.split(",") if x),
                         clip=args.clip)
    return finite_or_none({"report": str(Path(args.out_dir) / "report.md"),
                            "info": result["info"],
                            **{v: {k: result[v].get(k) for k in HEADLINE} for v in variants}})


def cmd_export(args) -> dict:
    from mjxfoot.policy import NumpyPolicy
    from mjxfoot.policy.onnx import to_onnx

    policy = NumpyPolicy.load(args.policy)
    path = to_onnx(policy, args.onnx, args.action)
    return {"policy": str(args.policy), "onnx": str(path),
            "action": args.action or policy.default_action, "obs_size": policy.obs_size,
            "bytes": path.stat().st_size}


def cmd_sweep(args) -> dict:
    from mjxfoot.jax_setup import setup_jax
    from mjxfoot.rl import sweep

    setup_jax()
    spec = sweep.load_spec(args.file)
    out = args.out_dir or f"runs/sweeps/{spec.name}"
    return sweep.run_sweep(spec, out, args.model_dir,
                           None if args.max_minutes is None else 60 * args.max_minutes,
                           progress=not args.no_progress)


OPTION_HELP = {
    "model_dir": "the MS-Human-700 folder (default: $MJXFOOT_MSHUMAN_DIR, "
                 "../shared/models/ms-human-700 beside the checkout, or mujoco-menagerie's)",
    "seed": "random seed (the episodes' start phases, the random poses)",
    "episodes": "episodes to run, each from a random phase of the reference",
    "no_progress": "no progress bar (logs and batch jobs)",
    "variant": "model variant: rigid, flex or flex-native",
    "variants": "model variants, comma-separated: rigid, flex, flex-native",
    "worlds": "worlds (parallel environments) in the batch",
    ("bench", "worlds"): "worlds in the batch, comma-separated for several",
    "steps": "steps of each rollout",
    ("bench", "steps"): "steps of each timed scan",
    "poses": "random in-range poses",
    "c_seconds": "seconds of MuJoCo C stepping on one thread for its rate (0: skip)",
    "learners": "learners, comma-separated: ppo, sac",
    "learner": "ppo (default) or sac",
    "png": "also draw the curves into this PNG",
    "out_dir": "folder the outputs go to",
    "input": "the motion file to retarget",
    "seconds": "seconds of the episode drawn",
    "width": "frame width in pixels", "height": "frame height in pixels",
    "filmstrip_frames": "frames side by side in a .png filmstrip",
}
"""Help of the options that several commands share (where an option gives none itself); a
(command, option) key is that command's own."""


def _fill_help(p: argparse.ArgumentParser) -> None:
    sub = next(a for a in p._actions if isinstance(a, argparse._SubParsersAction))
    for name, s in sub.choices.items():
        for action in s._actions:
            if action.help is None:
                action.help = OPTION_HELP.get((name, action.dest), OPTION_HELP.get(action.dest))


def parser() -> argparse.ArgumentParser:
    from mjxfoot.rl.recipe import RECIPES

    p = argparse.ArgumentParser(prog="mjxfoot", description=__doc__)
    p.add_argument("--debug", action="store_true",
                   help="on an error, show its traceback instead of the one-line message")
    sub = p.add_subparsers(dest="command", required=True)
    s = sub.add_parser("foot-mesh", help="generate the right and left foot meshes (OBJ)")
    s.add_argument("--out-dir", default="models")
    s.set_defaults(fn=cmd_foot_mesh)
    s = sub.add_parser("build", help="compile a model variant and print its sizes")
    s.add_argument("variant", choices=("rigid", "flex", "flex-native"))
    s.add_argument("--model-dir", default=None)
    s.add_argument("--xml", default=None, help="also save the compiled MJCF here")
    s.set_defaults(fn=cmd_build)
    s = sub.add_parser("validate-flex", help="flex (MJX-ready) foot against native flex")
    s.add_argument("--mjx-steps", type=int, default=100,
                   help="also step the flex rig in MJX and in C this many steps (0: skip)")
    s.add_argument("--impl", choices=("jax", "warp"), default="jax",
                   help="the MJX backend of --mjx-steps; warp also steps the flex-native rig")
    s.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                   help="a FlexMjxParams field of the flex foot, e.g. edges=spring")
    s.add_argument("--solver", action="append", default=[], metavar="FIELD=VALUE",
                   help="solve the flex foot with the training model's SolverOptions (8 Newton, "
                        "16 line search) changed by FIELD=VALUE, e.g. solver=cg, iterations=4 "
                        "(the native reference keeps the rig's converged solve); --solver "
                        "iterations=8 alone judges the training settings")
    s.set_defaults(fn=cmd_validate_flex)
    s = sub.add_parser("validate-mjx", help="MJX against MuJoCo C: tendon lengths and a rollout")
    s.add_argument("--model-dir", default=None)
    s.add_argument("--poses", type=int, default=64)
    s.add_argument("--steps", type=int, default=50)
    s.add_argument("--variants", default="rigid",
                   help="comma-separated: rigid, flex, flex-native (impl warp)")
    s.add_argument("--impl", default="jax", help="MJX backend(s), comma-separated: jax, warp")
    s.set_defaults(fn=cmd_validate_mjx)
    s = sub.add_parser("validate-tendons",
                       help="jumps in muscle-tendon length along the gait and one-joint sweeps")
    s.add_argument("--clip", default="models/clips/opensim_walk.npz",
                   help="the gait whose frames are checked and swept from")
    s.add_argument("--poses", type=int, default=64, help="random in-range poses swept from")
    s.add_argument("--samples", type=int, default=181, help="samples of each joint's range")
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--model-dir", default=None)
    s.set_defaults(fn=cmd_validate_tendons)
    s = sub.add_parser("validate-solver",
                       help="cheaper solver settings against a converged solve (MuJoCo C)")
    s.add_argument("--model-dir", default=None)
    s.add_argument("--variants", default="rigid,flex", help="comma-separated: rigid, flex")
    s.add_argument("--steps", type=int, default=200)
    s.add_argument("--seed", type=int, default=0)
    s.set_defaults(fn=cmd_validate_solver)
    s = sub.add_parser("retarget", help="markers, SMPL joints, a qpos clip or OpenSim IK "
                                        "coordinates (.mot) -> a clip (.npz)")
    s.add_argument("input")
    s.add_argument("--format", choices=("trc", "smpl", "qpos", "mot"), required=True,
                   help="mot: OpenSim inverse kinematics with the model's coordinate names")
    s.add_argument("--clip", required=True, help="the clip to write (.npz)")
    s.add_argument("--model-dir", default=None)
    s.add_argument("--up", choices=("y", "z"), default="y", help="up axis of trc/smpl input")
    s.add_argument("--fps", type=float, default=None, help="input frame rate if not in the file")
    s.add_argument("--source-model", default=None, help="MJCF whose joint order a qpos clip has")
    s.add_argument("--convention", choices=("same", "gait2354"), default="same",
                   help="mot: the IK model's coordinate signs (gait2354: knee flexion negative)")
    s.add_argument("--cutoff", type=float, default=6.0, help="low-pass cut-off, Hz (0: off)")
    s.add_argument("--one-cycle", action="store_true", help="cut one looping gait cycle")
    s.add_argument("--loop", action="store_true", help="the input is one looping cycle")
    s.add_argument("--treadmill", action="store_true",
                   help="a treadmill trial: the root advances at the belt speed, estimated from "
                        "the stance feet's backward slide")
    s.add_argument("--note", default="", help="appended to the clip's source text")
    s.set_defaults(fn=cmd_retarget)
    s = sub.add_parser("bench", help="physics steps per second, MJX and MuJoCo C")
    s.add_argument("--worlds", default="64,256")
    s.add_argument("--steps", type=int, default=50)
    s.add_argument("--c-seconds", type=float, default=2.0)
    s.add_argument("--variants", default="rigid,flex")
    s.add_argument("--impl", default="jax",
                   help="MJX backend(s), comma-separated: jax, warp (MuJoCo Warp; "
                        "mjxfoot.model.backend)")
    s.add_argument("--env", action="store_true",
                   help="time the batched imitation env (control steps/s) instead of physics")
    s.add_argument("--train", action="store_true",
                   help="time training iterations end to end (control steps/s; --steps = "
                        "iterations)")
    s.add_argument("--profile", action="store_true",
                   help="time each stage of the physics step, then the step under solver "
                        "settings and matmul precision (mjxfoot.tools.step_profile)")
    s.add_argument("--profile-parts", default="stages,env,settings",
                   help="--profile: which of stages, env, settings, costs to run (costs: the "
                        "step with one cost taken away at a time; not in the default)")
    s.add_argument("--settings", default=None, metavar="I,J,...",
                   help="--profile: indices into step_profile.DEFAULT_SETTINGS (default all)")
    s.add_argument("--warp-profile", action="store_true",
                   help="MuJoCo Warp's step in Warp itself (mjxfoot.tools.warp_profile): the "
                        "captured step with and without the conditional solver loop, CUDA-event "
                        "times per function, and MJX's scan under each JAX graph mode")
    s.add_argument("--warp-parts", default="graph,events,bridge",
                   help="--warp-profile: which of graph, rows, settings, block_dims, events, "
                        "bridge to run")
    s.add_argument("--row-margins", default="", metavar="M1,M2,...",
                   help="--warp-profile rows: constraint-row buffers as multiples of the JAX "
                        "backend's rows per world (the env's is 2)")
    s.add_argument("--flex-edges", default="linear",
                   choices=("linear", "equality", "spring", "foundation"),
                   help="--warp-profile: the flex foot's edges (the env's default: linear)")
    s.add_argument("--sweep", default=None, metavar="K1,K2,...",
                   help="time K vmapped training runs (mjxfoot sweep) of --worlds worlds each, "
                        "until the device runs out of memory")
    s.add_argument("--devices", default="1",
                   help="--train: device counts to time (worlds scale with them: weak scaling), "
                        "e.g. 1,2,4,8 on a multi-GPU node")
    s.add_argument("--learners", default="ppo,sac")
    s.add_argument("--preset", choices=("tiny", "paper"), default="paper",
                   help="--train: the learner preset whose networks and batch are timed")
    s.set_defaults(fn=cmd_bench)
    s = sub.add_parser("train", help="train a walking policy (stage 1 rigid, stage 2 flex)")
    s.add_argument("--stage", choices=("rigid", "flex", "flex-native"), default=None,
                   help="the model variant (default: the preset's, rigid)")
    s.add_argument("--preset", choices=("auto", "tiny", "paper"), default="auto",
                   help="auto: paper on a GPU, tiny on a CPU")
    s.add_argument("--learner", choices=("ppo", "sac"), default=None)
    s.add_argument("--recipe", choices=("none", *RECIPES), default=None,
                   help="train a shipped policy's chain of runs into --run-dir, each phase from "
                        "the last (stage1: from scratch, k_q = 2, hip weighted 5, the floor "
                        "clip; stage2: from --init-from on flex, the floor clip, the softer "
                        "contact; stage2-scratch); docs/training.md, Recipes")
    s.add_argument("--run-dir", default=None,
                   help="default runs/<stage>-<learner>-<preset> (runs/<recipe>-<preset>)")
    s.add_argument("--resume", action="store_true", help="continue the run in --run-dir")
    s.add_argument("--init-from", default=None,
                   help="stage 2: start from this stage-1 run folder's latest checkpoint, or from "
                        "a policy export (.npz: actor and normalizer; the critic starts fresh, "
                        "see ppo.critic_warmup_iterations)")
    s.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a config field, e.g. --set ppo.worlds=2048 (repeatable)")
    s.add_argument("--max-minutes", type=float, default=None,
                   help="stop (and checkpoint) after this much wall clock, compile included: "
                        "a chunk for a time-limited job; --resume continues")
    s.add_argument("--max-iterations", type=int, default=None,
                   help="stop after this many iterations (a chunk; --resume continues)")
    s.add_argument("--no-progress", action="store_true", help="no progress bar")
    s.add_argument("--model-dir", default=None)
    s.set_defaults(fn=cmd_train)
    s = sub.add_parser("eval", help="evaluate a policy export: falls, RMSE per joint, speed")
    s.add_argument("--policy", required=True, help="policy.npz or a run folder")
    s.add_argument("--variant", choices=("rigid", "flex", "flex-native"), default=None,
                   help="default: the variant the policy was trained on (flex-native: MuJoCo C "
                   "or MuJoCo Warp)")
    s.add_argument("--worlds", type=int, default=64)
    s.add_argument("--steps", type=int, default=None, help="default: the episode length")
    s.add_argument("--seed", type=int, default=0)
    _action_argument(s)
    s.add_argument("--impl", choices=("auto", "trained", "c", "jax", "warp"), default="auto",
                   help="the backend: auto = this machine's (MuJoCo C on a CPU, MuJoCo Warp or "
                   "MJX on a GPU); trained = the policy's own")
    s.add_argument("--score-clip", default=None,
                   help="also score the joint angles against this clip (.npz), the policy still "
                   "observing its own: stage 2 on stage 1's own kinematics against the clip "
                   "stage 1 tracked")
    from mjxfoot.envs.config import FLEX_EDGES  # dataclasses only: the parser stays light

    s.add_argument("--flex-edges", choices=FLEX_EDGES, default=None,
                   help="build the flex foot's edges this way (default: the policy's own, "
                   "env.flex_edges)")
    s.add_argument("--model-dir", default=None)
    s.set_defaults(fn=cmd_eval)
    s = sub.add_parser("policy-clip", help="a reference clip from a policy's own rollout "
                       "(phase-averaged; stage 2's 'mimic the rigid model' reference)")
    s.add_argument("--policy", required=True, help="policy.npz or a run folder")
    s.add_argument("--clip", required=True, help="the clip to write (.npz)")
    s.add_argument("--variant", choices=("rigid", "flex"), default=None,
                   help="default: the variant the policy was trained on")
    s.add_argument("--episodes", type=int, default=64)
    s.add_argument("--steps", type=int, default=None, help="default: the episode length")
    s.add_argument("--settle-s", type=float, default=1.0,
                   help="seconds of each episode left out (the start from the reference pose)")
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--model-dir", default=None)
    s.set_defaults(fn=cmd_policy_clip)
    s = sub.add_parser("lift-clip", help="a clip whose swing feet clear the floor, by the "
                       "least smooth change of hip, knee and ankle")
    s.add_argument("input", help="the clip to lift (.npz)")
    s.add_argument("--clip", required=True, help="the clip to write (.npz)")
    s.add_argument("--mm", type=float, default=15.0,
                   help="least height of the swing foot over the other foot")
    s.add_argument("--variant", choices=("rigid", "flex"), default="rigid",
                   help="whose foot must clear: the rigid capsules or the flex vertex spheres")
    s.add_argument("--edge", type=float, default=0.1,
                   help="share of each swing at either end left free (lift-off, landing)")
    s.add_argument("--smooth", type=float, default=300.0,
                   help="weight of the change's frame-to-frame second differences (0: frame "
                   "by frame, the least change)")
    s.add_argument("--open", action="store_true", help="the clip does not loop")
    s.add_argument("--model-dir", default=None)
    s.set_defaults(fn=cmd_lift_clip)
    s = sub.add_parser("touch-clip", help="a clip whose feet are on the floor at its own root "
                       "height while the person's were (force plates or kinematics), by the "
                       "least smooth change of hip, knee and ankle")
    s.add_argument("input", help="the clip to change (.npz), cut from the trial")
    s.add_argument("--clip", required=True, help="the clip to write (.npz)")
    s.add_argument("--mot", default=None,
                   help="the trial's force-plate GRF, OpenSim .mot (default: each foot's "
                   "stance from the clip's kinematics, Zeni et al. 2008)")
    s.add_argument("--mot-columns", default=None,
                   help="vertical-force columns of --mot: r=COLUMN,l=COLUMN")
    s.add_argument("--start-s", type=float, default=None,
                   help="with --mot: trial time of the clip's first frame (s)")
    s.add_argument("--variant", choices=("rigid", "flex"), default="rigid",
                   help="whose foot must touch: the rigid capsules or the flex vertex spheres")
    s.add_argument("--mm", type=float, default=None,
                   help="also hold each foot this far over the other in the plates' swings "
                   "(as lift-clip; default: swings as they are)")
    s.add_argument("--edge", type=float, default=0.1,
                   help="share of each plate swing at either end left free (with --mm)")
    s.add_argument("--root-offset-mm", type=float, default=None,
                   help="move the clip's root height by this much first (default: the mean "
                   "height of the feet over the plates' stance frames, downwards)")
    s.add_argument("--smooth", type=float, default=300.0,
                   help="weight of the change's frame-to-frame second differences")
    s.add_argument("--open", action="store_true", help="the clip does not loop")
    s.add_argument("--model-dir", default=None)
    s.set_defaults(fn=cmd_touch_clip)
    s = sub.add_parser("curves", help="learning curves of runs (PNG) and their last evaluation")
    s.add_argument("runs", nargs="+", help="run folders (or their metrics.jsonl)")
    s.add_argument("--png", default="curves.png")
    s.add_argument("--labels", default=None, help="comma-separated, one per run (default: "
                   "the folder names)")
    s.set_defaults(fn=cmd_curves)
    s = sub.add_parser("play", help="a policy export in plain MuJoCo C (sim-to-sim check)")
    s.add_argument("--policy", required=True, help="policy.npz or a run folder")
    s.add_argument("--variant", choices=("rigid", "flex", "flex-native"), default="flex-native")
    s.add_argument("--episodes", type=int, default=4)
    s.add_argument("--steps", type=int, default=None, help="default: the episode length")
    s.add_argument("--seed", type=int, default=0)
    _action_argument(s)
    s.add_argument("--model-dir", default=None)
    s.set_defaults(fn=cmd_play)
    s = sub.add_parser("render", help="a video (.mp4/.gif) or filmstrip (.png) of a policy or "
                       "the reference playback, drawn by MuJoCo's renderer (headless EGL)")
    s.add_argument("--policy", default="reference",
                   help="policy.npz, a run folder, or 'reference' (playback of the clip)")
    s.add_argument("--variant", choices=("rigid", "flex", "flex-native"), default="flex")
    s.add_argument("--out", "--video", dest="video", required=True,
                   help="FILE.mp4, FILE.gif or FILE.png (filmstrip); the JSON summary goes to "
                        "stdout")
    s.add_argument("--seconds", type=float, default=4.0)
    s.add_argument("--fps", type=int, default=50, help="a divisor of the 500 Hz physics rate")
    s.add_argument("--width", type=int, default=640)
    s.add_argument("--height", type=int, default=480)
    s.add_argument("--filmstrip-frames", type=int, default=6)
    s.add_argument("--no-contacts", action="store_true", help="hide contact points and forces")
    s.add_argument("--no-plantar", action="store_true",
                   help="no inset of the soles' contact-element forces")
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--model-dir", default=None)
    s.set_defaults(fn=cmd_render)
    s = sub.add_parser("sweep", help="a hyperparameter sweep: seeds and scalars vmapped into "
                       "one compiled run per group; resumes")
    s.add_argument("file", help="a sweep file defining SWEEP = SweepSpec(...)")
    s.add_argument("--out-dir", default=None, help="default runs/sweeps/<name>")
    s.add_argument("--max-minutes", type=float, default=None,
                   help="stop (and checkpoint) after this much wall clock; run again to resume")
    s.add_argument("--no-progress", action="store_true")
    s.add_argument("--model-dir", default=None)
    s.set_defaults(fn=cmd_sweep)
    s = sub.add_parser("export", help="a policy export (policy.npz) as ONNX")
    s.add_argument("--policy", required=True, help="policy.npz or a run folder")
    s.add_argument("--onnx", required=True, help="the .onnx file to write")
    _action_argument(s)
    s.set_defaults(fn=cmd_export)
    s = sub.add_parser("analyze", help="gait analysis of a policy: GRF, contact maps, strain, "
                       "ZMP, energy; report rigid vs flex")
    s.add_argument("--policy", required=True,
                   help="policy.npz or a run folder; 'reference' plays the reference clip back; "
                   "or one per variant: rigid=stage1.npz,flex=stage2.npz")
    s.add_argument("--variant", default="rigid,flex",
                   help="comma-separated: rigid, flex, flex-native (side by side in the report)")
    s.add_argument("--episodes", type=int, default=12)
    s.add_argument("--steps", type=int, default=None, help="default: the episode length")
    s.add_argument("--engine", choices=("auto", "mjx", "c"), default="auto",
                   help="auto: batched MJX on a GPU, MuJoCo C on a CPU (flex-native in MJX: "
                   "MuJoCo Warp)")
    s.add_argument("--stride", type=int, default=2,
                   help="record every this many physics steps (2: 250 Hz)")
    s.add_argument("--out-dir", default="analysis", help="metrics.json, figures, report.md")
    s.add_argument("--mot", default=None, help="human force-plate GRF, OpenSim .mot")
    s.add_argument("--mot-columns", default=None,
                   help="vertical-force columns of --mot: r=COLUMN,l=COLUMN")
    s.add_argument("--subject-mass", type=float, default=None,
                   help="kg, to normalize --mot (default: its mean force over whole cycles)")
    s.add_argument("--plantar", default=None,
                   help="plantar summary JSON {heel_peak_bw, forefoot_peak_bw}")
    s.add_argument("--foot", action="append", default=[], metavar="FIELD=VALUE",
                   help="the deformable foot's parameters changed (env.foot entries, e.g. "
                        "solref=-2e4:-5e2): the same policy on another foot")
    s.add_argument("--clip", default=None,
                   help="the clip --policy reference plays back (default: the env's)")
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--no-progress", action="store_true")
    s.add_argument("--model-dir", default=None)
    s.set_defaults(fn=cmd_analyze)
    s = sub.add_parser("doctor", help="check the installation: backend, versions, cache, model")
    s.add_argument("--model-dir", default=None)
    s.set_defaults(fn=cmd_doctor)
    for name, s in sub.choices.items():
        if name != "render":  # render's --out is the video
            s.add_argument("--out", default=None, help="also write the JSON result to this file")
    _fill_help(p)
    return p


def _one_line_warning(message, category, filename, lineno, file=None, line=None) -> None:
    print(f"warning: {message}", file=sys.stderr if file is None else file)


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    if not args.debug:  # a warning is one line, as an error is; --debug shows where from
        warnings.showwarning = _one_line_warning
    try:
        result = args.fn(args)
    except (MjxfootError, ValueError) as err:
        if args.debug:
            raise
        print(f"mjxfoot: error: {err}", file=sys.stderr)
        return 2
    _write(result, getattr(args, "out", None))
    if result.get("all_ok") is False:
        print("mjxfoot: doctor: some checks failed (see FAIL lines)", file=sys.stderr)
        return 1
    if result.get("all_pass") is False:
        print(f"mjxfoot: {args.command}: some targets missed (see 'pass')", file=sys.stderr)
        return 1
    if result.get("stopped_by"):  # a signal stopped training: it is not a finished run
        print(f"mjxfoot: {args.command}: stopped by {result['stopped_by']} with a checkpoint; "
              "the same command with --resume goes on", file=sys.stderr)
        return 128 + int(getattr(signal, result["stopped_by"]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
