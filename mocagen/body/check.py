"""``mocagen template check``: recompute the template's figures and hold them to the
bounds below (stature, PCA reconstruction error, BMI span, mirror symmetry). Figures
that need anny (held-out PCA error, population statistics) are recomputed on freshly
sampled bodies when anny is installed, and read from the build record (``meta``)
otherwise, which the report says."""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mocagen.body.skeleton import NUM_JOINTS
from mocagen.body.template import Template

log = logging.getLogger(__name__)

STATURE_MEAN_TOL_M = 0.02
STATURE_SD_TOL = 0.25
PCA10_RANGE_MM = (5.0, 12.0)
PCA50_MAX_MM = 3.4
BMI_SPAN = (18.0, 38.0)  # the population must reach below the first and above the second
MIRROR_MAX = 1e-4


@dataclass
class Check:
    name: str
    value: Any
    bound: str
    ok: bool


@dataclass
class CheckReport:
    checks: list[Check] = field(default_factory=list)
    figures: dict[str, Any] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return all(c.ok for c in self.checks)

    def add(self, name: str, value: Any, bound: str, ok: bool) -> None:
        self.checks.append(Check(name, value, bound, bool(ok)))

    def as_dict(self) -> dict[str, Any]:
        return {"ok": self.ok, "checks": [c.__dict__ for c in self.checks], "figures": self.figures}


def _heldout_figures(t: Template, n: int, seed: int) -> dict[str, Any] | None:
    """PCA RMSE and population statistics on n new bodies, or None without anny."""
    try:
        from mocagen.body import anny_source, population
        from mocagen.body.derive import aligned_population, population_stats
        from mocagen.body.shape_space import ShapeSpace, reconstruction_rmse_mm
    except ImportError:
        return None
    try:
        a = anny_source.load_anny()
    except Exception as exc:  # anny missing: DependencyError; anything else is reported
        log.info("held-out figures from the build record (%s)", exc)
        return None
    scale = float(t.meta.get("options", {}).get("local_scale", 1.0))
    pop = population.sample_population(a, n, np.random.default_rng(seed), local_scale=scale)
    verts, _ = aligned_population(a, pop)
    space = ShapeSpace(t.vertices, t.shape_dirs, t.shape_std)
    rmse = {str(k): reconstruction_rmse_mm(space, verts, k) for k in (10, 20, 50)}
    return {"pca_heldout_rmse_mm": rmse, "population": population_stats(pop), "source": f"recomputed on {n} new bodies"}


def check_template(t: Template, n_heldout: int = 200, seed: int = 7) -> CheckReport:
    from mocagen.body.atlas_report import atlas_report

    r = CheckReport()
    # 1. Skeleton and skinning.
    r.add("joints", len(t.joint_names), "== 58", len(t.joint_names) == NUM_JOINTS)
    r.add("parents before children", bool(all(t.parents[i] < i for i in range(1, NUM_JOINTS))), "true",
          all(t.parents[i] < i for i in range(1, NUM_JOINTS)))  # fmt: skip
    wsum = t.skin_weights.sum(axis=1)
    r.add("skin weight row sums", float(np.abs(wsum - 1).max()), "|sum - 1| <= 1e-5", np.abs(wsum - 1).max() <= 1e-5)
    # 2. Atlas.
    at = atlas_report(t.vertices, t.faces, t.face_parts, t.corner_uv, t.vertex_flip, t.uv_flip)
    r.figures["atlas"] = at
    parts_present = sorted(int(p) for p in np.unique(t.face_parts))
    r.add("parts", len(parts_present), "== 24 (1..24)", parts_present == list(range(1, 25)))
    r.add("empty or disconnected parts", at["empty_parts"] + at["disconnected_parts"], "none",
          not at["empty_parts"] and not at["disconnected_parts"])  # fmt: skip
    r.add("non-disc parts", at["non_disc_parts"], "none", not at["non_disc_parts"])
    uv_lo, uv_hi = float(t.corner_uv.min()), float(t.corner_uv.max())
    r.add("UV range", [uv_lo, uv_hi], "within [0, 1]", uv_lo >= 0.0 and uv_hi <= 1.0)
    r.add("flipped UV triangles", at["flipped_triangles"], "== 0", at["flipped_triangles"] == 0)
    r.add("collapsed UV triangles", at["degenerate_triangles"], "== 0", at["degenerate_triangles"] == 0)
    r.add("mirror faces with the wrong part", at["mirror_label_mismatches"], "== 0", at["mirror_label_mismatches"] == 0)
    r.add("mirror error", at["mirror_error"], f"<= {MIRROR_MAX}", at["mirror_error"] <= MIRROR_MAX)
    r.figures["distortion_deg"] = {"mean": at["distortion_mean_deg"], "p95": at["distortion_p95_deg"]}
    # 3. Shape space and population (recomputed when anny is installed).
    held = _heldout_figures(t, n_heldout, seed) if n_heldout > 0 else None
    src = held or {**{k: t.meta.get(k) for k in ("pca_heldout_rmse_mm", "population")}, "source": "build record"}
    r.figures["heldout_source"] = src["source"]
    rmse = src["pca_heldout_rmse_mm"] or {}
    r10, r50 = float(rmse.get("10", np.nan)), float(rmse.get("50", np.nan))
    r.add("PCA RMSE @10 (mm)", r10, f"in [{PCA10_RANGE_MM[0]}, {PCA10_RANGE_MM[1]}]", PCA10_RANGE_MM[0] <= r10 <= PCA10_RANGE_MM[1])
    r.add("PCA RMSE @50 (mm)", r50, f"< {PCA50_MAX_MM}", r50 < PCA50_MAX_MM)
    pop = src["population"] or {}
    for sex in ("male", "female"):
        s = pop.get(sex, {})
        mean, sd = s.get("stature_mean_m", np.nan), s.get("stature_sd_m", np.nan)
        smean, ssd = s.get("survey_stature_mean_m", np.nan), s.get("survey_stature_sd_m", np.nan)
        r.add(f"{sex} stature mean (m)", mean, f"{smean} +- {STATURE_MEAN_TOL_M}", abs(mean - smean) <= STATURE_MEAN_TOL_M)
        r.add(f"{sex} stature SD (m)", sd, f"{ssd} +- 25%", abs(sd - ssd) <= STATURE_SD_TOL * ssd)
    bmin, bmax = pop.get("bmi_min", np.nan), pop.get("bmi_max", np.nan)
    r.add("BMI range", [bmin, bmax], f"reaches < {BMI_SPAN[0]} and > {BMI_SPAN[1]}", bmin < BMI_SPAN[0] and bmax > BMI_SPAN[1])
    r.figures["joint_regressor_heldout_error_mm"] = t.meta.get("joint_regressor_heldout_error_mm")
    return r


# How far a template derived on another machine may lie from the shipped one. The
# derivation runs float32 torch/warp kernels whose rounding depends on the CPU; the
# differences they leave are far below a millimetre, while any change of the derivation
# itself (options, anny version) moves the body by millimetres.
MATCH_TOLERANCE_UM = {"vertices": 20.0, "joints": 20.0, "shape_dirs": 50.0}


def compare_templates(t: Template, ref: Template) -> CheckReport:
    """How ``t`` (e.g. a re-derivation) differs from ``ref`` (the shipped template): the
    largest vertex, rest-joint and shape-direction differences in micrometres (a shape
    direction compared up to its sign, per unit beta), and whether topology, skeleton,
    parts and charts are the same. Checks against MATCH_TOLERANCE_UM."""
    r = CheckReport()
    same_topology = t.faces.shape == ref.faces.shape and np.array_equal(t.faces, ref.faces)
    r.add("same faces", bool(same_topology), "identical", same_topology)
    if not same_topology or t.vertices.shape != ref.vertices.shape or t.shape_dirs.shape != ref.shape_dirs.shape:
        return r
    um = 1e6
    dv = float(np.abs(t.vertices.astype(np.float64) - ref.vertices).max() * um)
    dj = float(np.abs(t.joint_template - ref.joint_template).max() * um)
    a, b = t.shape_dirs.astype(np.float64), ref.shape_dirs.astype(np.float64)
    ds = np.minimum(np.abs(a - b).reshape(len(a), -1).max(1), np.abs(a + b).reshape(len(a), -1).max(1)) * um
    tol = MATCH_TOLERANCE_UM
    r.add("max vertex difference (um)", dv, f"<= {tol['vertices']}", dv <= tol["vertices"])
    r.add("max rest-joint difference (um)", dj, f"<= {tol['joints']}", dj <= tol["joints"])
    r.add("max shape-direction difference (um)", float(ds.max()), f"<= {tol['shape_dirs']}", ds.max() <= tol["shape_dirs"])
    parts = int((t.face_parts != ref.face_parts).sum())
    r.add("faces with another part", parts, "== 0", parts == 0)
    duv = float(np.abs(t.corner_uv - ref.corner_uv).max())
    r.add("max chart (U, V) difference", duv, "<= 1e-3", duv <= 1e-3)
    r.figures["shape_direction_difference_um"] = [round(float(x), 3) for x in ds]
    r.figures["content_hashes"] = {"checked": t.content_hash, "reference": ref.content_hash}
    return r
