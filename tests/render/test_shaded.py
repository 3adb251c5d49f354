"""Shaded previews line up with the IUV silhouette."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from mocagen.geometry.projection import frame_camera, make_camera

pytestmark = pytest.mark.gl


def test_shaded_preview_matches_iuv_silhouette(gl_context, fake_body) -> None:
    from mocagen.render.iuv import IUVRenderer
    from mocagen.render.shaded import render_shaded

    b = fake_body
    fc = frame_camera(make_camera(25, 10, 3.0, 50), b.joints, b.vertices)
    rgb = render_shaded(b.vertices, b.faces, fc, 224)
    assert rgb.shape == (224, 224, 3) and rgb.dtype == np.uint8
    with IUVRenderer(b, 224, 224, channels=("iuv",)) as r:
        sil = r.render_frame(b.vertices, fc).iuv[..., 0] > 0
    fg = rgb.max(-1) > 20
    iou = (fg & sil).sum() / (fg | sil).sum()
    assert iou > 0.93
    near = cv2.dilate(sil.astype(np.uint8), np.ones((5, 5), np.uint8)) > 0
    assert (rgb[~near] == 0).all()  # background away from the body
    lum = rgb[sil].mean(-1)
    assert lum.max() - lum.min() > 60  # shaded, not flat
    white = render_shaded(b.vertices, b.faces, (fc.K, fc.R, fc.t), (224, 224), background=(255, 255, 255))
    assert (white[0, 0] == 255).all()
