"""Sampling a realistic adult body population from anny.

A body is anny's 6 phenotypes (gender, age, muscle, weight, height, proportions) plus
its 254 local changes. Sampled like this (all from an explicit np.random.Generator):

1. sex 50/50 (anny gender: 0 = male, 1 = female; a small mix toward the other end),
   adult morphological age uniform in 18..65 years (children 2..17 and elders 65..90
   by option), mapped to anny's age axis with anny's own calibration anchors;
   muscle from anny's age/sex-conditional Beta distributions, proportions uniform.
2. Local changes in groups (limb lengths, limb girths, torso, hips, stomach, breasts,
   neck, head, hands/feet, face): left/right pairs share one value plus a small
   asymmetry, each group has its own spread (``LOCAL_SIGMA``).
3. Stature and BMI are then *solved for*, not left to the sliders: a target stature is
   drawn per sex from the ANSUR II survey (Gordon C.C. et al. 2014, "2012
   Anthropometric Survey of U.S. Army Personnel: Methods and Summary Statistics",
   NATICK/TR-15/007: stature men 1756.3 mm SD 68.6, women 1628.5 mm SD 64.0) and a
   target BMI from a log-normal fitted to US adults (NHANES 2015-2018, Fryar et al.
   2021, NHSR 160: mean BMI men 29.1, women 29.6), clipped to 16.5..42; anny's height
   slider and an adiposity axis (weight slider, then fat local changes) are found by
   bisection so each body meets its targets. Mass = mesh volume x 985 kg/m^3.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mocagen.body.anny_source import AnnyArrays, blend_coefficients, rest_bodies

STATURE_M = {"male": (1.7563, 0.0686), "female": (1.6285, 0.0640)}  # ANSUR II mean, SD
BMI_LOGNORMAL = {"male": (np.log(28.2), 0.20), "female": (np.log(28.0), 0.24)}  # median, sigma
BMI_RANGE = (16.5, 42.0)
BODY_DENSITY = 985.0  # kg/m^3
# anny's morphological-age calibration (anny/data/shape_calibration, identical for both sexes)
_ANNY_AGE = np.array([0.0, 0.05, 0.215, 0.415, 0.67, 0.77, 0.83, 1.0])
_YEARS = np.array([0.0, 1.0, 4.0, 11.0, 16.0, 18.0, 64.0, 110.0])
_MUSCLE_BETA = {  # anny's conditional Beta(alpha, beta) anchors on _ANNY_AGE
    "male": ([1.306, 0.01, 0.913, 0.555, 0.627, 0.608, 1.46, 0.98], [1.037, 0.293, 0.984, 2.342, 0.715, 1.192, 1.63, 0.81]),
    "female": ([1.0, 0.014, 1.129, 0.512, 0.626, 0.574, 0.46, 0.531], [1.005, 0.395, 0.953, 0.559, 0.643, 0.739, 1.997, 2.278]),
}
BISECTION_STEPS = 9
AGE_RANGES = {"adult": (18.0, 65.0), "child": (2.0, 17.0), "elder": (65.0, 90.0)}

# Local-change groups (matched by substring, first match wins) and their spread.
LOCAL_GROUPS: list[tuple[str, tuple[str, ...]]] = [
    ("limb_length", ("length", "upperlegs-height", "lowerlegs-height", "leg-height", "lowerleg-height", "upperleg-height")),
    ("limb_girth", ("upperarm", "lowerarm", "upperleg", "lowerleg", "thigh", "calf", "knee", "ankle", "wrist", "valgus")),
    ("torso", ("torso", "shoulder-dist", "napetowaist", "waisttohip", "frontchest", "bust", "underbust", "waist-circ", "pectoral", "dorsi")),
    ("hips", ("hip", "buttocks", "pelvis", "bulge")),
    ("stomach", ("stomach",)),
    ("breast", ("breast",)),
    ("neck", ("neck",)),
    ("head", ("head", "forehead")),
    ("extremity", ("hand", "foot", "fingers")),
    ("face", ("cheek", "chin", "ear", "eye", "mouth", "nose")),
]
LOCAL_SIGMA = {
    "limb_length": 0.35, "limb_girth": 0.30, "torso": 0.30, "hips": 0.30, "stomach": 0.25,
    "breast": 0.35, "neck": 0.25, "head": 0.25, "extremity": 0.30, "face": 0.12,
}  # fmt: skip
ASYMMETRY = 0.15  # left/right difference, as a fraction of the group's spread
# Adiposity beyond anny's weight slider: these local changes move together.
FAT_CHANGES = {
    "measure-waist-circ-incr": 1.0, "measure-hips-circ-incr": 0.6, "measure-bust-circ-incr": 0.5,
    "measure-underbust-circ-incr": 0.6, "torso-scale-depth-incr": 0.5, "stomach-pregnant-incr": 0.35,
    "l-upperleg-fat-incr": 1.0, "r-upperleg-fat-incr": 1.0, "l-lowerleg-fat-incr": 0.6, "r-lowerleg-fat-incr": 0.6,
    "l-upperarm-fat-incr": 1.0, "r-upperarm-fat-incr": 1.0, "l-lowerarm-fat-incr": 0.6, "r-lowerarm-fat-incr": 0.6,
    "measure-thigh-circ-incr": 0.7, "buttocks-volume-incr": 0.5, "neck-double-incr": 0.6,
    "measure-neck-circ-incr": 0.5, "head-fat-incr": 0.4, "measure-upperarm-circ-incr": 0.5,
}  # fmt: skip


@dataclass
class Population:
    """N sampled bodies. phenotypes (N, 6) in anny's label order, local_changes (N, 254),
    sex (N,) "male"/"female", age_years (N,), vertices (N, V, 3) float32 rest (our frame,
    not yet aligned), bone_heads (N, 104, 3), stature_m, mass_kg, bmi (N,)."""

    phenotypes: np.ndarray
    local_changes: np.ndarray
    sex: np.ndarray
    age_years: np.ndarray
    vertices: np.ndarray
    bone_heads: np.ndarray
    stature_m: np.ndarray
    mass_kg: np.ndarray
    bmi: np.ndarray


def body_measures(vertices: np.ndarray, faces: np.ndarray, chunk: int = 64) -> tuple[np.ndarray, np.ndarray]:
    """Stature (m, top to sole along y) and mass (kg, closed-mesh volume x density) of (N, V, 3).

    Bodies are measured ``chunk`` at a time: the same numbers bit for bit as all at once,
    but the (V, chunk) float64 copies stay in cache (11x faster at N = 300) and memory
    does not grow with N (all 2,781 MOCA bodies at once took ~5 GB)."""
    stature = vertices[..., 1].max(-1) - vertices[..., 1].min(-1)
    volume = np.empty(len(vertices))
    i0, i1, i2 = faces[:, 0], faces[:, 1], faces[:, 2]
    for lo in range(0, len(vertices), chunk):
        # Divergence theorem with the x component only: V = sum_f mean(x_f) * n_x(f) / 2,
        # n = (v1 - v0) x (v2 - v0). Three gathers of two coordinates, no full cross product.
        # Vertex-major (V, n) copies make each gather a run of contiguous rows.
        x, y, z = (np.ascontiguousarray(vertices[lo : lo + chunk, :, k].T, dtype=np.float64) for k in range(3))
        y0, z0 = y[i0], z[i0]
        nx = (y[i1] - y0) * (z[i2] - z0) - (z[i1] - z0) * (y[i2] - y0)
        volume[lo : lo + chunk] = np.abs(np.einsum("fn,fn->n", x[i0] + x[i1] + x[i2], nx)) / 6.0
    return stature, volume * BODY_DENSITY


def _group_of(label: str) -> str:
    for group, keys in LOCAL_GROUPS:
        if any(k in label for k in keys):
            return group
    return "face"


def sample_local_changes(rng: np.random.Generator, labels: list[str], female: np.ndarray, scale: float = 1.0) -> np.ndarray:
    """(N, L) local changes in [-1, 1], L/R pairs tied. ``female`` (N,) bool widens breasts."""
    n, L = female.shape[0], len(labels)
    out = np.zeros((n, L))
    index = {lab: i for i, lab in enumerate(labels)}
    for i, lab in enumerate(labels):
        if lab.startswith("r-") and "l-" + lab[2:] in index:
            continue  # drawn with its left twin
        sigma: np.ndarray = np.full(n, LOCAL_SIGMA[_group_of(lab)] * scale)
        if "breast" in lab:
            sigma = sigma * np.where(female, 1.0, 0.4)
        value = rng.normal(0.0, 1.0, n) * sigma
        out[:, i] = value
        if lab.startswith("l-") and "r-" + lab[2:] in index:
            out[:, i] = value + rng.normal(0.0, 1.0, n) * sigma * ASYMMETRY
            out[:, index["r-" + lab[2:]]] = value + rng.normal(0.0, 1.0, n) * sigma * ASYMMETRY
    return np.clip(out, -1.0, 1.0)


def _years_to_anny_age(years: np.ndarray) -> np.ndarray:
    return np.interp(years, _YEARS, _ANNY_AGE)


def _sample_muscle(rng: np.random.Generator, anny_age: np.ndarray, sex: np.ndarray) -> np.ndarray:
    out = np.empty_like(anny_age)
    for s, (alpha, beta) in _MUSCLE_BETA.items():
        m = sex == s
        a = np.interp(anny_age[m], _ANNY_AGE, alpha)
        b = np.interp(anny_age[m], _ANNY_AGE, beta)
        out[m] = rng.beta(np.maximum(a, 0.3), np.maximum(b, 0.3))
    return 0.15 + 0.7 * out  # keep clear of the sliders' caricature ends


def _apply_adiposity(a: AnnyArrays, z: np.ndarray, phen: np.ndarray, local: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Adiposity z in [-2, 2]: z in [-1, 1] moves the weight slider 0..1, beyond that the
    FAT_CHANGES (positive up to +1, negative down to -0.5)."""
    phen = phen.copy()
    local = local.copy()
    phen[:, a.phenotype_labels.index("weight")] = np.clip(0.5 + 0.5 * z, 0.0, 1.0)
    extra = np.where(z > 1, z - 1, np.where(z < -1, 0.5 * (z + 1), 0.0))
    for lab, w in FAT_CHANGES.items():
        i = a.local_change_labels.index(lab)
        local[:, i] = np.clip(local[:, i] + w * extra, -1.0, 1.0)
    return phen, local


def _measure(a: AnnyArrays, phen: np.ndarray, local: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    verts, heads = rest_bodies(a, blend_coefficients(a, phen, local))
    stature, mass = body_measures(verts, a.faces)
    return verts, heads, stature, mass


def sample_population(a: AnnyArrays, n: int, rng: np.random.Generator, ages: str = "adult", local_scale: float = 1.0) -> Population:
    """Sample ``n`` bodies meeting per-body stature and BMI targets (see module docstring)."""
    # 1. Phenotypes and local changes.
    sex = np.where(rng.random(n) < 0.5, "male", "female")
    female = sex == "female"
    years = rng.uniform(*AGE_RANGES[ages], n)
    anny_age = _years_to_anny_age(years)
    phen = np.zeros((n, len(a.phenotype_labels)))
    col = {lab: i for i, lab in enumerate(a.phenotype_labels)}
    phen[:, col["gender"]] = np.where(female, 1.0 - 0.12 * rng.random(n), 0.12 * rng.random(n))
    phen[:, col["age"]] = anny_age
    phen[:, col["muscle"]] = _sample_muscle(rng, anny_age, sex)
    phen[:, col["proportions"]] = rng.uniform(0.0, 1.0, n)
    base_local = sample_local_changes(rng, a.local_change_labels, female, local_scale)
    # 2. Targets.
    mean = np.where(female, STATURE_M["female"][0], STATURE_M["male"][0])
    sd = np.where(female, STATURE_M["female"][1], STATURE_M["male"][1])
    target_stature = mean + sd * rng.normal(0.0, 1.0, n)
    mu = np.where(female, BMI_LOGNORMAL["female"][0], BMI_LOGNORMAL["male"][0])
    sig = np.where(female, BMI_LOGNORMAL["female"][1], BMI_LOGNORMAL["male"][1])
    target_bmi = np.clip(np.exp(mu + sig * rng.normal(0.0, 1.0, n)), *BMI_RANGE)
    if ages != "adult":  # children and elders: anny's own height for the age, BMI kept moderate
        target_bmi = np.clip(target_bmi, 15.0, 32.0)
    # 3. Solve the height slider (stature is linear in it: probe both ends once) and the
    #    adiposity z by bisection on BMI, re-aiming the height after every step.
    h = np.full(n, 0.5)
    z = np.zeros(n)
    lo, hi = np.full(n, -2.0), np.full(n, 2.0)
    slope = np.ones(n)
    if ages == "adult":
        p0, loc = _apply_adiposity(a, z, phen, base_local)
        p1 = p0.copy()
        p0[:, col["height"]], p1[:, col["height"]] = 0.0, 1.0
        s0, s1 = _measure(a, p0, loc)[2], _measure(a, p1, loc)[2]
        slope = np.maximum(s1 - s0, 1e-3)
        h = np.clip((target_stature - s0) / slope, 0.0, 1.0)
    for _ in range(BISECTION_STEPS):
        phen[:, col["height"]] = h
        p, loc = _apply_adiposity(a, z, phen, base_local)
        _, _, stature, mass = _measure(a, p, loc)
        if ages == "adult":
            h = np.clip(h + (target_stature - stature) / slope, 0.0, 1.0)
        too_fat = mass / stature**2 > target_bmi
        hi = np.where(too_fat, z, hi)
        lo = np.where(too_fat, lo, z)
        z = 0.5 * (lo + hi)
    phen[:, col["height"]] = h
    p, loc = _apply_adiposity(a, z, phen, base_local)
    verts, heads, stature, mass = _measure(a, p, loc)
    return Population(p, loc, sex, years, verts, heads, stature, mass, mass / stature**2)
