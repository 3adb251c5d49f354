"""The pipeline's keypoints and skinning equal the body stage's reference."""

from __future__ import annotations

import numpy as np

from mocagen.body.lbs import ShapedBody, pose_body
from mocagen.body.template import load_template
from mocagen.pipeline.frames import _keypoints


def test_fused_skinning_matches_pose_body(tiny_template_path) -> None:
    t = load_template(tiny_template_path)
    rng = np.random.default_rng(1)
    beta = rng.normal(size=50).astype(np.float32)
    theta = rng.normal(size=(9, 58, 3)) * 0.4
    trans = rng.normal(size=(9, 3))
    posed = ShapedBody(t, beta).pose(theta, trans)
    verts, joints = posed.vertices, posed.joints
    ref = pose_body(t, theta, beta, trans)
    assert verts.shape == ref.vertices.shape and verts.dtype == np.float32
    assert np.abs(verts - ref.vertices).max() < 1e-5  # metres
    assert np.abs(joints - ref.joints).max() < 1e-5
    lsp, coco = _keypoints(t, verts)
    np.testing.assert_allclose(lsp[3], t.lsp14_regressor @ ref.vertices[3], atol=1e-5)
    np.testing.assert_allclose(coco[8], t.coco17_regressor @ ref.vertices[8], atol=1e-5)
