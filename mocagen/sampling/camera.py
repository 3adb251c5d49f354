"""Camera distributions: one random camera per sequence (the recipe's ``sampling.camera``).

``sample_camera(rng, spec, look_at) -> Camera`` draws azimuth around the look-at point
(0 = in front of the body), elevation, distance, field of view, roll and the person's
height in the crop, then builds the camera with ``mocagen.geometry.projection.make_camera``
(conventions, projection and per-frame framing live there). ``sample_clip_camera`` aims
that camera at a clip's root path, drawn from ``camera_rng`` (seeded by the recipe seed
and the clip's ids); the renderer receives the finished camera.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from mocagen.geometry.projection import Camera, make_camera
from mocagen.sampling.split import derive_rng

Range = tuple[float, float]
LOOK_AT_HEIGHT_M = 0.9  # look-at point above the mean root position (roughly the pelvis)


def person_px_default(out_size: int) -> Range:
    """The person's box side when ``person_px`` is None: [150, 180] px at 224, scaled."""
    return (150.0 * out_size / 224.0, 180.0 * out_size / 224.0)


def _draw(rng: np.random.Generator, r: Range) -> float:
    """A uniform draw on [lo, hi]; lo == hi is a constant and draws nothing."""
    return float(r[0]) if r[1] == r[0] else float(rng.uniform(r[0], r[1]))


@dataclass(frozen=True)
class CameraSpec:
    """Distributions of the per-sequence camera: the recipe's ``sampling.camera`` section
    (``mocagen.recipe.schema`` uses this class; its bounds are checked where the recipe is
    loaded, ``mocagen.recipe.schema.LIMITS``). Ranges are uniform [low, high]; degrees,
    metres, pixels.

    Attributes:
        azimuth_deg: rotation of the camera around the world Y axis through the look-at
            point; 0 = in front of the body (camera on +Z), 90 = on the person's left (+X).
        elevation_deg: angle above the horizontal plane, clipped to [-85, 85].
        distance_m: camera centre to look-at point.
        fov_deg: vertical field of view of the full frame (``image_size``).
        roll_deg: rotation around the optical axis.
        person_px: longer side of the person's box in the output crop, pixels (None:
            ``person_px_default(out_size)``, [150, 180] scaled by out_size / 224).
        image_size: (width, height) of the full frame the camera films, pixels.
        projection: "perspective" or "orthographic" (same scale at the look-at point).
        per: one camera per "sequence" (MOCA; shared by its identities) or per "clip"
            (sequence, identity); ``camera_rng`` seeds it accordingly.
    """

    azimuth_deg: tuple[float, float] = (-180.0, 180.0)
    elevation_deg: tuple[float, float] = (-10.0, 30.0)
    distance_m: tuple[float, float] = (3.0, 8.0)
    fov_deg: tuple[float, float] = (30.0, 60.0)
    roll_deg: tuple[float, float] = (0.0, 0.0)
    person_px: tuple[float, float] | None = None
    image_size: tuple[int, int] = (1920, 1080)
    projection: Literal["perspective", "orthographic"] = "perspective"
    per: Literal["sequence", "clip"] = "sequence"


def sample_camera(
    rng: np.random.Generator, spec: CameraSpec | None = None, look_at: np.ndarray | None = None, out_size: int = 224
) -> Camera:
    """Sample the camera of one sequence.

    Args:
        rng: the sequence's generator (seeded from recipe seed + sequence id).
        spec: distributions; None = CameraSpec() defaults.
        look_at: (3,) world point the camera aims at, e.g. the mean pelvis position of the
            sequence; default (0, 1, 0).
        out_size: side of the square crop, pixels (person_px's default scales with it).
    """
    spec = spec or CameraSpec()
    px_range = spec.person_px or person_px_default(out_size)
    # Fixed draw order, so adding a field later never reshuffles the others.
    az, el, dist, fov, roll, px = (
        _draw(rng, spec.azimuth_deg), _draw(rng, spec.elevation_deg), _draw(rng, spec.distance_m),
        _draw(rng, spec.fov_deg), _draw(rng, spec.roll_deg), _draw(rng, px_range),
    )  # fmt: skip
    size = (int(spec.image_size[0]), int(spec.image_size[1]))
    return make_camera(az, el, dist, fov, look_at, roll, px, size, int(out_size), spec.projection)


def camera_rng(seed: int, spec: CameraSpec, sequence_id: str, identity_id: str) -> np.random.Generator:
    """The generator of one clip's camera: seeded by (seed, sequence id) when ``spec.per``
    is "sequence" (every body of a sequence shares its camera), by (seed, sequence id,
    identity id) when it is "clip"."""
    keys = (sequence_id,) if spec.per == "sequence" else (sequence_id, identity_id)
    return derive_rng(seed, "camera", *keys)


def sample_clip_camera(rng: np.random.Generator, spec: CameraSpec, root_translation: np.ndarray, out_size: int) -> Camera:
    """The camera of one clip, aimed at the mean of ``root_translation`` (T, 3) metres
    (the root path of the frames it films) + LOOK_AT_HEIGHT_M.

    A clip that travels (walk, run) moves the camera back by the largest horizontal
    distance of the root from that point, so the sampled distance holds from the nearest
    point of the path and the camera is never inside it. The tracking crop keeps the
    person's size in the frame either way. ``out_size``: side of the square crop, pixels.
    """
    root = np.asarray(root_translation, np.float64)
    look_at = root.mean(axis=0) + [0.0, LOOK_AT_HEIGHT_M, 0.0]
    cam = sample_camera(rng, spec, look_at, out_size)
    reach = float(np.hypot(*(root[:, [0, 2]] - look_at[[0, 2]]).T).max())
    if reach < 1e-6:
        return cam
    return make_camera(cam.azimuth_deg, cam.elevation_deg, cam.distance_m + reach, cam.fov_deg, look_at,
                       cam.roll_deg, cam.person_px, cam.image_size, cam.out_size, cam.projection)
