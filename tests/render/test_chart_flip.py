"""The horizontal flip of an IUV frame is exact on the template's charts: render a body,
render its mirror image, flip one and compare (part labels, and U, V on interior pixels)."""

from __future__ import annotations

import numpy as np
import pytest

pytestmark = pytest.mark.gl

SIZE = 256


def _camera() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """K, R, t of a camera on the mirror plane x = 0 (principal point at the image centre,
    so the world mirror x -> -x is the image mirror x -> W - 1 - x)."""
    from mocagen.geometry.projection import look_at_rotation

    eye, target = np.array([0.0, 1.0, 3.6]), np.array([0.0, 0.95, 0.0])
    R = look_at_rotation(eye, target)
    K = np.array([[440.0, 0.0, (SIZE - 1) / 2], [0.0, 440.0, (SIZE - 1) / 2], [0.0, 0.0, 1.0]])
    return K, R, -R @ eye


def _interior(labels: np.ndarray) -> np.ndarray:
    """(H, W) bool: foreground pixels whose 3 x 3 neighbourhood holds one label."""
    import cv2

    k = np.ones((3, 3), np.uint8)
    lo = cv2.erode(labels, k)
    hi = cv2.dilate(labels, k)
    return (labels > 0) & (lo == hi)


@pytest.fixture(scope="module")
def frames(template, gl_context):
    """(IUV of a posed body, IUV of its mirror image), both rendered."""
    from mocagen.body.lbs import pose_body
    from mocagen.render.iuv import IUVRenderer

    rng = np.random.default_rng(11)
    theta = rng.normal(scale=0.3, size=(58, 3))
    theta[0] = 0.0
    theta[1] = [0.0, 0.5, 0.0]  # turned, so both sides of many parts show
    body = pose_body(template, theta[None]).vertices[0].astype(np.float64)
    mirror = body[template.vertex_flip] * np.array([-1.0, 1.0, 1.0])
    K, R, t = _camera()
    with IUVRenderer(template, SIZE, SIZE, channels=("iuv",)) as r:
        return r.render(body, K, R, t).iuv.copy(), r.render(mirror, K, R, t).iuv.copy()


def _compare(flipped: np.ndarray, other: np.ndarray) -> tuple[float, np.ndarray]:
    """(share of interior pixels with the same label, |dU|, |dV| (N, 2) on those)."""
    inner = _interior(flipped[..., 0]) & _interior(other[..., 0])
    same = inner & (flipped[..., 0] == other[..., 0])
    d = np.abs(flipped[..., 1:].astype(int) - other[..., 1:].astype(int))[same]
    return same.sum() / max(inner.sum(), 1), d


def test_flipped_frame_is_the_frame_of_the_mirror_body(template, frames):
    from mocagen.body.atlas import flip_iuv

    body, mirror = frames
    assert (body[..., 0] > 0).sum() > 6000 and len(np.unique(body[..., 0])) >= 20
    share, d = _compare(flip_iuv(body, template.uv_flip), mirror)
    assert share > 0.999, share  # the same part on interior pixels
    # U, V equal on interior pixels (measured: all 5,713 pixels, difference 0); 1/255 is
    # what 8-bit rounding at a tie could cost
    assert len(d) > 4000 and d.max() <= 1 and (d == 0).mean() > 0.99, (np.bincount(d.ravel()), d.max())


def test_the_old_flip_rule_does_not_fit_these_charts(template, frames):
    """Mirror copies (labels swapped, torso U -> 1 - U) are not DensePose's layout: the same
    comparison through the version-1 rule fails on most parts."""
    from mocagen.body.atlas import flip_iuv, v1_uv_flip

    body, mirror = frames
    share, d = _compare(flip_iuv(body, v1_uv_flip()), mirror)
    assert share > 0.999
    assert (d > 8).any(1).mean() > 0.2
