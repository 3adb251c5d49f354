"""``mocagen template build``: derive the body template from anny.

Steps: load anny (anny_source) -> merge its 104 bones' skin weights onto our 58 joints ->
sample a body population (population) -> align and fit the 50-component PCA shape space
(shape_space) -> fit the joint and keypoint regressors (regressors) -> build the IUV
atlas from the template's own arrays (atlas.rechart) -> measure everything on held-out bodies -> write the
template file (template).
"""

from __future__ import annotations

import logging
import time
from pathlib import Path
from typing import Any

import numpy as np

from mocagen import __version__
from mocagen.body import anny_source, population, regressors
from mocagen.body.atlas import rechart
from mocagen.body.atlas_parts import PART_FLIP, vertex_mirror
from mocagen.body.shape_space import align_bodies, fit_shape_space, reconstruction_rmse_mm
from mocagen.body.skeleton import FLIP_PERMUTATION, JOINT_INDEX, JOINT_NAMES, PARENTS, SMPL24_INDEX
from mocagen.body.template import Template, derived_template_path, save_template

log = logging.getLogger(__name__)

DEFAULTS: dict[str, Any] = {
    "seed": 20191027,  # ICCV 2019's first day; any fixed value makes the build repeatable
    "n_fit": 1500,
    "n_heldout": 300,
    "n_regressor": 300,
    "n_betas": 50,
    "skin_k": 8,
    "local_scale": 0.85,
}


def top_k_weights(W: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """(V, J) dense weights -> (V, k) int32 indices, (V, k) float32 weights renormalized to 1."""
    idx = np.argsort(-W, axis=1)[:, :k]
    w = np.take_along_axis(W, idx, axis=1)
    w = w / w.sum(axis=1, keepdims=True)
    return idx.astype(np.int32), w.astype(np.float32)


def population_stats(pop: population.Population) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for sex in ("male", "female"):
        m = pop.sex == sex
        out[sex] = {
            "n": int(m.sum()),
            "stature_mean_m": float(pop.stature_m[m].mean()),
            "stature_sd_m": float(pop.stature_m[m].std(ddof=1)),
            "survey_stature_mean_m": population.STATURE_M[sex][0],
            "survey_stature_sd_m": population.STATURE_M[sex][1],
        }
    out["bmi_min"], out["bmi_max"] = float(pop.bmi.min()), float(pop.bmi.max())
    out["bmi_p5"], out["bmi_p95"] = (float(x) for x in np.percentile(pop.bmi, [5, 95]))
    return out


def aligned_population(a: anny_source.AnnyArrays, pop: population.Population) -> tuple[np.ndarray, np.ndarray]:
    """Aligned rest vertices (N, V, 3) float32 and joints (N, 58, 3) of a population: the
    pelvis of every body over the origin (align_bodies), joint 0 on the floor below it."""
    joints = anny_source.joint_positions(a, pop.vertices, pop.bone_heads)
    off = align_bodies(pop.vertices, joints[:, JOINT_INDEX["pelvis"]])
    joints = joints + off[:, None, :]
    joints[:, 0] = joints[:, JOINT_INDEX["pelvis"]] * np.array([1.0, 0.0, 1.0])
    return pop.vertices + off[:, None, :].astype(np.float32), joints


def _with_mirrors(verts: np.ndarray, joints: np.ndarray, flip: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Bodies (N, V, 3) and joints (N, 58, 3) followed by their x-mirror images."""
    m = np.array([-1.0, 1.0, 1.0])
    mv = (verts[:, flip] * m.astype(np.float32)).astype(np.float32)
    mj = joints[:, FLIP_PERMUTATION] * m
    return np.concatenate([verts, mv]), np.concatenate([joints, mj])


def _keypoints(a: anny_source.AnnyArrays, mean_v: np.ndarray, W: np.ndarray, heads: np.ndarray, joint_reg):
    head_mask = W[:, [JOINT_INDEX["head"], JOINT_INDEX["neck3"]]].sum(1) > 0.5
    eyes = {side: heads[a.bone_labels.index(f"eye.{s}")] for side, s in (("left", "L"), ("right", "R"))}
    face = regressors.face_landmark_vertices(mean_v, head_mask, eyes)
    return regressors.keypoint_regressors(joint_reg, face)


def build_template(out: str | Path | None = None, **options: Any) -> Template:
    """Derive the template from anny and write it to ``out`` (default: the cache path)."""
    cfg = {**DEFAULTS, **options}
    t0 = time.perf_counter()
    rng = np.random.default_rng(cfg["seed"])
    # 1. anny and the merged skin weights.
    a = anny_source.load_anny()
    W = anny_source.merged_skin_weights(a)
    # 2. Population: fit bodies and held-out bodies sampled the same way.
    log.info("sampling %d + %d bodies from anny", cfg["n_fit"], cfg["n_heldout"])
    pop = population.sample_population(a, cfg["n_fit"] + cfg["n_heldout"], rng, local_scale=cfg["local_scale"])
    verts, joints = aligned_population(a, pop)
    fit, held = slice(0, cfg["n_fit"]), slice(cfg["n_fit"], None)
    # 3. PCA shape space, fitted on the bodies and their mirror images: the mean is then
    #    exactly left/right symmetric (the atlas needs it) and a mirrored body stays in the space.
    flip = vertex_mirror(a.template_vertices)
    fit_v, fit_j = _with_mirrors(verts[fit], joints[fit], flip)
    space = fit_shape_space(fit_v, cfg["n_betas"])
    rmse = {str(n): reconstruction_rmse_mm(space, verts[held], n) for n in (10, 20, 50)}
    log.info("held-out PCA RMSE: %s mm", {k: round(v, 2) for k, v in rmse.items()})
    # 4. Regressors: joints (root on the ground under the pelvis, head top a vertex), keypoints.
    V = verts.shape[1]
    top = anny_source.head_top_vertex(a)
    fixed = {0: np.zeros(V), JOINT_INDEX["head_top"]: np.eye(1, V, top)[0]}
    n_reg = cfg["n_regressor"]
    reg_v, reg_j = _with_mirrors(verts[:n_reg], joints[:n_reg], flip)
    joint_reg = regressors.fit_joint_regressor(reg_v, reg_j, W, fixed)
    reg_err = regressors.regressor_error_mm(joint_reg, verts[held], joints[held])
    # Mean bone heads moved so anny's root (our pelvis) sits on the mean body's pelvis: only
    # used to find the eye vertices for the COCO face keypoints.
    mean_heads = pop.bone_heads[fit].mean(0)
    mean_heads += np.asarray(joint_reg @ space.mean.astype(np.float64))[JOINT_INDEX["pelvis"]] - mean_heads[0]
    lsp, coco = _keypoints(a, space.mean, W, mean_heads, joint_reg)
    skin_idx, skin_w = top_k_weights(W, cfg["skin_k"])
    meta: dict[str, Any] = {
        "mocagen_version": __version__,
        "source": "anny (Apache-2.0 code, CC0 MakeHuman assets), local_changes='default'",
        "options": cfg,
        "pca_heldout_rmse_mm": rmse,
        "joint_regressor_heldout_error_mm": {"mean": reg_err[0], "max": reg_err[1]},
        "population": population_stats(pop),
        "build_seconds": None,
    }
    template = Template(
        vertices=space.mean, faces=a.faces.astype(np.int32), joint_names=JOINT_NAMES, parents=PARENTS,
        skin_indices=skin_idx, skin_weights=skin_w, joint_regressor=joint_reg,
        shape_dirs=space.dirs, shape_std=space.std, face_parts=np.ones(len(a.faces), np.uint8),
        corner_uv=np.zeros((len(a.faces), 3, 2), np.float32), lsp14_regressor=lsp, coco17_regressor=coco,
        joint_flip=FLIP_PERMUTATION, part_flip=PART_FLIP, vertex_flip=vertex_mirror(space.mean), smpl24_index=SMPL24_INDEX, meta=meta,
    )  # fmt: skip
    # 5. Atlas from the template's arrays as stored (float32), as ``rechart`` makes it for any
    #    template file: a template rechart-ed from its geometry is this file, bit for bit.
    from mocagen.body.template import load_template

    path = Path(out) if out is not None else derived_template_path()
    save_template(template, path)
    template = rechart(load_template(path))
    template.meta["build_seconds"] = round(time.perf_counter() - t0, 1)
    digest = save_template(template, path)
    log.info("template written to %s (sha256 %s..., %.0f s)", path, digest[:12], template.meta["build_seconds"])
    return load_template(path)
