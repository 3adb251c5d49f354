"""The GL IUV pass against the pure-numpy reference rasterizer (render_fakes)."""

from __future__ import annotations

import numpy as np
import pytest
from render_fakes import boundary_band, rasterize_reference

from mocagen.errors import RenderError
from mocagen.geometry.projection import frame_camera, make_camera
from mocagen.render.groundtruth import check_surface_reprojection

pytestmark = pytest.mark.gl

VIEWS = [(0, 0, "perspective"), (35, 20, "perspective"), (90, 5, "perspective"),
         (160, 50, "perspective"), (200, -10, "orthographic")]  # fmt: skip


@pytest.fixture(scope="module")
def renderer(gl_context, fake_body):
    from mocagen.render.iuv import IUVRenderer

    with IUVRenderer(fake_body, 224, 224, channels=("iuv", "depth", "depth_mm", "face_id", "barycentric")) as r:
        yield r


@pytest.mark.parametrize("az,el,projection", VIEWS)
def test_gl_matches_reference(renderer, fake_body, az, el, projection) -> None:
    b = fake_body
    fc = frame_camera(make_camera(az, el, 3.0, 50, projection=projection), b.joints, b.vertices)
    f = renderer.render_frame(b.vertices, fc)
    ref = rasterize_reference(b.vertices, b.faces, b.face_parts, b.corner_uv, fc.K, fc.R, fc.t, 224, 224, projection)
    parts, Ir = f.iuv[..., 0], ref["I"]
    assert f.iuv.shape == (224, 224, 3) and f.iuv.dtype == np.uint8
    assert (Ir > 0).sum() > 2500  # the body is really there
    core = ~boundary_band(Ir)
    assert (parts == Ir)[core].mean() >= 0.995
    assert (parts != Ir).sum() <= 0.002 * (Ir > 0).sum() + 3  # even counting the band
    same = (parts == Ir) & (Ir > 0)
    assert np.abs(f.iuv[..., 1].astype(int) - np.rint(ref["U"] * 255))[same].max() <= 1
    assert np.abs(f.iuv[..., 2].astype(int) - np.rint(ref["V"] * 255))[same].max() <= 1
    # depth: metres within 0.1 mm, background 0; uint16 mm rounded
    assert np.abs(f.depth - ref["z"])[same].max() < 1e-4
    assert (f.depth[parts == 0] == 0).all() and (f.iuv[parts == 0] == 0).all()
    np.testing.assert_array_equal(f.depth_mm, np.rint(f.depth * 1000).astype(np.uint16))
    # face ids: the same faces win except on ties along shared edges
    assert (f.face_id == ref["face"]).mean() > 0.999
    assert ((f.face_id >= 0) == (parts > 0)).all()
    bary = f.barycentric[parts > 0]
    # pixel coverage uses snapped (sub-pixel fixed point) vertices, interpolation does not
    assert bary.min() >= -0.05 and np.abs(bary.sum(-1) - 1).max() < 1e-5
    check = check_surface_reprojection(f.face_id, f.barycentric, b.vertices, b.faces, fc.K, fc.R, fc.t, projection, f.depth)
    assert check.passed, check.message
    assert check.worst < 0.1  # px
    assert np.isin(np.unique(parts), np.r_[0, np.unique(b.face_parts)]).all()


def test_person_height_and_left_right(renderer, fake_body) -> None:
    b = fake_body
    cam = make_camera(0, 0, 4.0, 45, person_px=160)
    fc = frame_camera(cam, b.joints, b.vertices)
    parts = renderer.render_frame(b.vertices, fc).iuv[..., 0]
    rows, cols = np.flatnonzero((parts > 0).any(1)), np.flatnonzero((parts > 0).any(0))
    # the body is taller (1.85 m) than wide (1.64 m): its height is person_px
    assert 158 <= rows.max() - rows.min() + 1 <= 161
    assert 130 <= cols.max() - cols.min() + 1 <= 150
    assert abs((rows.max() + rows.min()) / 2 - 111.5) <= 1.0
    assert abs((cols.max() + cols.min()) / 2 - 111.5) <= 1.0
    # frontal view: the person's left hand (part 4) is on the image right
    c4, c3 = np.nonzero(parts == 4)[1], np.nonzero(parts == 3)[1]
    assert c4.min() > 112 > c3.max()
    # and the head (23/24) is above the feet (5/6)
    assert np.nonzero(np.isin(parts, (23, 24)))[0].max() < np.nonzero(np.isin(parts, (5, 6)))[0].min()


def test_culling_is_exact_on_closed_mesh(gl_context, fake_body) -> None:
    from mocagen.render.iuv import IUVRenderer

    b = fake_body
    fc = frame_camera(make_camera(60, 15, 3.0, 50), b.joints, b.vertices)
    with IUVRenderer(b, 160, 160) as culled, IUVRenderer(b, 160, 160, cull=False) as both:
        a, c = culled.render_frame(b.vertices, fc), both.render_frame(b.vertices, fc)
    np.testing.assert_array_equal(a.iuv, c.iuv)
    np.testing.assert_array_equal(a.depth, c.depth)


def test_non_square_and_repeatable(gl_context, fake_body) -> None:
    from mocagen.render.iuv import IUVRenderer

    b = fake_body
    cam = make_camera(20, 10, 3.0, 50)
    fc = frame_camera(cam, b.joints, b.vertices, out_size=96)
    K = fc.K.copy()
    K[0, 2] += 32  # a 160 x 96 image with the crop in its middle
    with IUVRenderer(b, 160, 96, channels=("iuv",)) as r:
        f1, f2 = r.render(b.vertices, K, fc.R, fc.t), r.render(b.vertices, K, fc.R, fc.t)
        assert f1.depth is None and f1.face_id is None
    ref = rasterize_reference(b.vertices, b.faces, b.face_parts, b.corner_uv, K, fc.R, fc.t, 160, 96)
    assert f1.iuv.shape == (96, 160, 3)
    np.testing.assert_array_equal(f1.iuv, f2.iuv)
    assert (f1.iuv[..., 0] == ref["I"]).mean() > 0.998


def test_renderer_input_errors(gl_context, fake_body) -> None:
    from mocagen.render.iuv import IUVRenderer

    with pytest.raises(RenderError, match="unknown channels"):
        IUVRenderer(fake_body, 64, 64, channels=("rgb",))
    with IUVRenderer(fake_body, 32, 32) as r, pytest.raises(RenderError, match="expected shape"):
        r.render(fake_body.vertices[:10], np.eye(3), np.eye(3), np.zeros(3))


def test_render_batch_equals_single_frames(renderer, fake_body) -> None:
    b = fake_body
    rng = np.random.default_rng(5)
    verts, cams = [], []
    for k in range(11):  # more frames than slots in flight
        a = rng.uniform(0, 2 * np.pi)
        Ry = np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])
        v = (b.vertices @ Ry.T).astype(np.float32)
        verts.append(v)
        cams.append(frame_camera(make_camera(20 * k, 10, 3.0, 50), b.joints @ Ry.T, v))
    batch = renderer.render_batch(np.stack(verts), cams, in_flight=4)
    assert len(batch) == 11
    for v, fc, got in zip(verts, cams, batch, strict=True):
        want = renderer.render_frame(v, fc)
        np.testing.assert_array_equal(got.iuv, want.iuv)
        np.testing.assert_array_equal(got.depth, want.depth)
        np.testing.assert_array_equal(got.face_id, want.face_id)
    # straight into (T, ...) arrays, from vertices already in render-mesh order
    out = renderer.batch_arrays(11)
    expanded = np.stack(verts)[:, renderer.mesh.vertex_index]
    again = renderer.render_batch(expanded, cams, out=out, expanded=True)
    for k, want in enumerate(batch):
        assert np.shares_memory(again[k].iuv, out["iuv"])
        np.testing.assert_array_equal(out["iuv"][k], want.iuv)
        np.testing.assert_array_equal(out["depth"][k], want.depth)
        np.testing.assert_array_equal(out["face_id"][k], want.face_id)
        np.testing.assert_array_equal(out["barycentric"][k], want.barycentric)
    with pytest.raises(RenderError, match="cameras"):
        renderer.render_batch(np.stack(verts[:2]), cams[:1])
    with pytest.raises(RenderError, match="render-mesh positions"):
        renderer.render_batch(np.stack(verts[:2]), cams[:2], expanded=True)
