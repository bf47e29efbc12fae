"""Point retargeting (markers or keypoints) -> scaled model -> IK with site registration.

1. Segment scale factors from point distances against the same distances between the model's
   sites (pelvis width, thigh, shank, foot length); the model is scaled through MjSpec.
2. IK on the fixed correspondences alone (anatomical markers, SMPL joints).
3. Registration: each site moves to its point's mean position in its body's frame over the
   trial: cluster markers freely, fixed ones at most `landmark_slack` from where they started
   (skin, soft tissue and shoe; OpenSim's scale step does the same on a static trial).
4. IK on all points; registration and IK once more; residuals reported per point.
"""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp
import mujoco
import numpy as np
from tqdm.auto import tqdm

from mjxfoot.model import musculoskeletal as ms
from mjxfoot.retarget import ik, scale
from mjxfoot.retarget.sites import CLUSTERS, landmark_site, marker_kind
from mjxfoot.retarget.sources import PointTrajectories

SITE_PREFIX = "marker_"


@dataclasses.dataclass(frozen=True)
class MarkerSettings:
    landmark_slack: float = 0.025
    """How far registration may move an anatomical marker from its bone landmark, m."""
    scale: bool = True
    """Scale bone lengths to the subject."""
    scale_passes: int = 2
    """Scale refinements: factors from distances at the fitted poses, not at the rest pose."""
    passes: int = 2
    """Registration + IK passes after the first, anatomical-only one."""


def _spec(model_dir, factors):
    spec = ms.make_mjx_ready(ms.load_spec(model_dir))
    scale.scale_segments(spec, factors)
    return spec


def _with_sites(model_dir, factors, sites: dict) -> mujoco.MjModel:
    spec = _spec(model_dir, factors)
    for name, (body, pos) in sites.items():
        spec.body(body).add_site(name=SITE_PREFIX + name, pos=pos, group=3)
    return spec.compile()


def _landmarks(model, names) -> dict:
    return {n: landmark_site(model, k[2], k[1]) for n in names
            if (k := marker_kind(n)) and k[0] == "landmark"}


@dataclasses.dataclass(frozen=True)
class Correspondences:
    """How a point set pairs with the model: initial sites, which are free, which pairs scale."""

    sites: dict  # name -> (body, local position [3])
    free: frozenset  # names whose site is registered freely (marker clusters)
    measures: dict  # segment -> (point a, point b); '{S}'/'{side}' expand to both sides

    def measure_pairs(self):
        for segment, (a, b) in self.measures.items():
            if "{" not in a:
                yield segment, a, b
                continue
            for side in ("r", "l"):
                fmt = {"S": side.upper(), "side": {"r": "right", "l": "left"}[side]}
                yield f"{segment}_{side}", a.format(**fmt), b.format(**fmt)


def opensim_markers(model, names) -> Correspondences:
    """The OpenSim gait marker set: landmarks on bone meshes, clusters registered."""
    sites = _landmarks(model, names)
    for n in names:
        kind = marker_kind(n)
        if kind and kind[0] == "cluster":
            sites[n] = (CLUSTERS[kind[2]].format(side=kind[1]), np.zeros(3))
    free = frozenset(n for n in sites if marker_kind(n)[0] == "cluster")
    return Correspondences(sites, free, scale.MEASURES)


def smpl_keypoints(model, names) -> Correspondences:
    """The paper's 18 SMPL keypoint correspondences (joint centres and trunk points)."""
    from mjxfoot.retarget.sites import SMPL_MEASURES, SMPL_SITES

    sites = {n: (b, np.array(p)) for n, (b, p) in SMPL_SITES.items() if n in names}
    return Correspondences(sites, frozenset(), SMPL_MEASURES)


def _site_paths(model, sites, qpos) -> dict:
    """name -> [T, 3] world positions of `sites` along `qpos` (MuJoCo C forward kinematics)."""
    data = mujoco.MjData(model)
    out = {n: [] for n in sites}
    for q in qpos:
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        for n, (body, pos) in sites.items():
            b = model.body(body).id
            out[n].append(data.xpos[b] + data.xmat[b].reshape(3, 3) @ pos)
    return {n: np.array(v) for n, v in out.items()}


def estimate_scales(model: mujoco.MjModel, traj: PointTrajectories, corr: Correspondences,
                    qpos: np.ndarray | None = None) -> dict[str, float]:
    """Segment factors: point distances in the data over the same distances on the model, both
    averaged over the frames; the model is posed as fitted (`qpos`) or at rest."""
    poses = np.repeat(model.key_qpos[:1], len(traj.positions), 0) if qpos is None else qpos
    paths = _site_paths(model, {n: corr.sites[n] for n in corr.sites if n not in corr.free},
                        poses)
    factors = {}
    for key, a, b in corr.measure_pairs():
        if a in paths and b in paths:
            data = np.linalg.norm(traj.positions[:, traj.names.index(a)]
                                  - traj.positions[:, traj.names.index(b)], axis=-1)
            ok = np.isfinite(data)
            model_d = np.linalg.norm(paths[a] - paths[b], axis=-1)
            factors[key] = float(np.mean(data[ok]) / np.mean(model_d[ok]))
    return factors


def _initial_root(model, traj) -> np.ndarray:
    """x0: root translation from the pelvis markers of frame 0, everything else 0."""
    pelvis = [i for i, n in enumerate(traj.names) if n.endswith(("ASIS", "PSIS", "hip"))]
    centre = np.nanmean(traj.positions[0, pelvis], axis=0)
    root = model.body("pelvis").pos
    return np.array([-(centre[1] - root[1]), centre[2] - root[2] - 0.03, centre[0] - root[0]])


def _solve(model, traj, names, weights, settings, x0, progress, solver=None):
    """IK over all frames in chunks. Returns qpos [T, nq], err [T, M], and the solver to reuse."""
    kin = ik.kinematics_of(model, [SITE_PREFIX + n for n in names])
    solve = solver or ik.make_solver(kin, settings)
    idx = [traj.names.index(n) for n in names]
    targets, w = traj.positions[:, idx], weights
    xs, errs, x = [], [], jnp.asarray(x0, jnp.float32)
    steps = range(0, len(targets), settings.chunk)
    for s in tqdm(steps, desc="IK", unit="chunk", disable=not progress, leave=False):
        chunk = slice(s, s + settings.chunk)
        t, ww = _pad(targets[chunk], settings.chunk), _pad(w[chunk], settings.chunk, 0.0)
        x_c, e_c = solve(kin.mx, x, jnp.asarray(t, jnp.float32), jnp.asarray(ww, jnp.float32))
        n = len(targets[chunk])
        xs.append(np.asarray(x_c[:n]))
        errs.append(np.asarray(e_c[:n]))
        x = x_c[n - 1]
    x_all = np.concatenate(xs)
    qpos = np.stack([np.asarray(ik.full_qpos(kin, jnp.asarray(xi))) for xi in x_all])
    return qpos, np.concatenate(errs), solve


def _pad(a, n, value=None):
    if len(a) == n:
        return a
    fill = np.repeat(a[-1:], n - len(a), axis=0) if value is None else np.full(
        (n - len(a),) + a.shape[1:], value)
    return np.concatenate([a, fill])


def register(model, qpos, traj, sites: dict, free: frozenset, slack: float) -> dict:
    """Move each site to its point's mean body-frame position (fixed ones within `slack`)."""
    data = mujoco.MjData(model)
    local = {n: [] for n in sites}
    for t, q in enumerate(qpos):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        for n, (body, _) in sites.items():
            b = model.body(body).id
            p = traj.positions[t, traj.names.index(n)]
            if np.all(np.isfinite(p)):
                local[n].append(data.xmat[b].reshape(3, 3).T @ (p - data.xpos[b]))
    out = {}
    for n, (body, prior) in sites.items():
        mean = np.mean(local[n], axis=0)
        if n not in free:
            step = mean - prior
            mean = prior + step * min(1.0, slack / max(np.linalg.norm(step), 1e-12))
        out[n] = (body, mean)
    return out


def retarget_points(traj: PointTrajectories, corr_of, model_dir=None,
                    settings: MarkerSettings = MarkerSettings(),
                    ik_settings: ik.IKSettings = ik.IKSettings(), progress: bool = True):
    """Joint trajectories [T, nq] of the model's joints fitting `traj`, and a report.

    `corr_of(model, names) -> Correspondences` says how the points pair with the model."""
    plain = _spec(model_dir, {}).compile()
    corr = corr_of(plain, traj.names)
    if len(corr.sites) - len(corr.free) < 4:
        raise ValueError(f"{traj.source}: only {len(corr.sites)} known points (e.g. OpenSim "
                         "R.ASIS, R.Knee, R.Heel or SMPL joints); check the names and --format")
    names = list(corr.sites)
    fixed = np.array([n not in corr.free for n in names], float)
    valid = np.isfinite(traj.positions[:, [traj.names.index(n) for n in names]]).all(-1)
    factors, solver, qpos = {}, None, None
    x0 = np.zeros(len(ik.kinematics_of(plain, []).free))
    x0[:3] = _initial_root(plain, traj)
    for _ in range(1 + (settings.scale_passes if settings.scale else 0)):
        if settings.scale:  # refine factors at the poses fitted so far
            scaled = _spec(model_dir, factors).compile()
            corr_s = corr_of(scaled, traj.names)
            step = estimate_scales(scaled, traj, corr_s, qpos)
            factors = {k: factors.get(k, 1.0) * v for k, v in step.items()}
        sites = dict(corr_of(_spec(model_dir, factors).compile(), traj.names).sites)
        model = _with_sites(model_dir, factors, sites)
        qpos, err, solver = _solve(model, traj, names, valid * fixed, ik_settings, x0, progress,
                                   solver)
    for _ in range(settings.passes):
        sites = register(model, qpos, traj, sites, corr.free, settings.landmark_slack)
        model = _with_sites(model_dir, factors, sites)
        qpos, err, _ = _solve(model, traj, names, valid.astype(float), ik_settings, x0, progress,
                              solver)
    err = np.where(valid, err, np.nan)
    report = {
        "scale_factors": factors,
        "points": len(names),
        "residual_mm": {n: {"mean": float(1e3 * np.nanmean(err[:, i])),
                            "max": float(1e3 * np.nanmax(err[:, i]))} for i, n in enumerate(names)},
        "residual_mean_mm": float(1e3 * np.nanmean(err)),
        "residual_max_mm": float(1e3 * np.nanmax(err)),
        "residual_per_frame_mm": (1e3 * np.nanmean(err, axis=1)).round(2).tolist(),
        "input_forward_speed_mps": _marker_speed(traj),
    }
    return qpos, report


def _marker_speed(traj: PointTrajectories) -> float:
    pelvis = [i for i, n in enumerate(traj.names) if n.endswith(("ASIS", "PSIS", "hip"))]
    x = np.nanmean(traj.positions[:, pelvis, 0], axis=1)
    return float((x[-1] - x[0]) / ((len(x) - 1) / traj.fps))
