"""The IUV atlas: DensePose parts, disc charts, mirror symmetry, the flip rule, the PNG."""

from __future__ import annotations

import numpy as np
import pytest

from mocagen.body import atlas, uv
from mocagen.body.atlas import (
    PART_FLIP,
    atlas_failures,
    atlas_report,
    build_atlas,
    flip_iuv,
    v1_uv_flip,
)
from mocagen.body.atlas_layout import LAYOUT, MARGIN, part_direction

# Angle distortion |3D corner angle - UV corner angle| over all skin corners, measured on the
# template (mean body, 27,420 faces): mean 9.9 deg, p95 33.0 deg. DensePose's charts fill
# their square in both coordinates, so each conformal chart (p95 1.0 to 2.3 deg on limbs and
# torso) is stretched around the part: p95 10 to 28 deg on limbs and torso (the thin lower
# arms and legs most). Feet (cut open towards each toe) 12.7, head halves 11.4 (ears,
# nostrils, lips); hands, laid out as an opened glove by projection onto the hand's plane,
# 67 deg (the sides of the fingers, seen edge-on). The bounds leave about 20 %.
DISTORTION_MEAN_BOUND_DEG = 12.0
DISTORTION_P95_BOUND_DEG = 40.0
LIMB_TORSO_P95_BOUND_DEG = 33.0
CURVED_PART_P95_BOUND_DEG = 15.5
HAND_P95_BOUND_DEG = 80.0
# Share of a chart's area covered twice. Limbs and torso: none. Measured on the template:
# hands 0.14 % (fingers over one another in the projection), head halves 0.14 % (eyelid
# and lip corners), feet 0.04 % (toe webs).
HAND_OVERLAP_BOUND = 0.04
CURVED_OVERLAP_BOUND = 0.006


def _grid(n: int) -> tuple[np.ndarray, np.ndarray]:
    """An n x n vertex unit square in the z = 0 plane, counter-clockwise triangles."""
    x, y = np.meshgrid(np.linspace(0, 1, n), np.linspace(0, 1, n))
    verts = np.stack([x.ravel(), y.ravel(), np.zeros(n * n)], 1)
    idx = np.arange(n * n).reshape(n, n)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, 1:].ravel(), idx[1:, :-1].ravel()
    faces = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    return verts, faces


def test_part_flip_is_densepose_symmetry_and_an_involution():
    want = [0, 1, 2, 4, 3, 6, 5, 8, 7, 10, 9, 12, 11, 14, 13, 16, 15, 18, 17, 20, 19, 22, 21, 24, 23]
    assert PART_FLIP.tolist() == want
    assert (PART_FLIP[PART_FLIP] == np.arange(25)).all()
    for p in range(1, 25):  # a left part's mirror is the right part of the same kind
        name, other = atlas.PART_NAMES[p], atlas.PART_NAMES[PART_FLIP[p]]
        assert name.replace("left", "X").replace("right", "X") == other.replace("left", "X").replace("right", "X")


def test_disc_check_tells_disc_annulus_and_sphere_apart():
    verts, faces = _grid(6)
    assert uv.disc_check(faces).is_disc
    ring = faces[np.abs(verts[faces].mean(1)[:, :2] - 0.5).max(1) > 0.25]  # square with a hole
    chk = uv.disc_check(ring)
    assert (chk.components, chk.euler, chk.boundary_loops) == (1, 0, 2)
    tetra = np.array([[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2]])
    assert (uv.disc_check(tetra).euler, uv.disc_check(tetra).boundary_loops) == (2, 0)


def test_overlap_fraction_sees_a_folded_chart():
    verts, faces = _grid(5)
    flat = verts[:, :2] * 0.9 + 0.05
    assert uv.uv_overlap_fraction(flat[faces]) == 0.0
    folded = flat.copy()
    folded[:, 0] = np.where(folded[:, 0] > 0.5, 1.0 - folded[:, 0], folded[:, 0])  # right half folded onto the left
    assert 0.9 < uv.uv_overlap_fraction(folded[faces]) <= 1.0


def test_lscm_of_a_flat_square_is_a_similarity():
    verts, faces = _grid(8)
    out = uv.lscm(verts, faces, np.array([0, 63]), np.array([[0.0, 0.0], [2.0, 2.0]]))
    np.testing.assert_allclose(out, 2.0 * verts[:, :2], atol=1e-9)
    assert uv.angle_distortion_deg(verts, faces, out[faces]).max() < 1e-6


def test_cut_opens_a_grid_along_a_path_and_keeps_a_disc():
    verts, faces = _grid(7)  # 7 x 7 vertices; vertex (row r, col c) = 7 r + c
    topo = uv.edge_topology(faces)
    path = [(7 * r + 3, 7 * (r + 1) + 3) for r in range(3)]  # from the bottom edge to the centre
    cut = np.array([tuple(e) in path for e in topo.edges.tolist()])
    new_faces, new_to_old = uv.split_corners(faces, cut)
    assert len(new_to_old) == 49 + 3  # the 3 path vertices short of the tip are doubled
    assert uv.disc_check(new_faces).is_disc
    assert (new_to_old[new_faces] == faces).all()
    # extremity_cut on a flat square: the centre is the only extremity, cut straight to an edge
    auto = uv.extremity_cut(verts, faces, radius=0.2)
    assert 3 <= auto.sum() <= 4 and uv.disc_check(uv.split_corners(faces, auto)[0]).is_disc


def test_untangle_unfolds_a_pushed_vertex():
    verts, faces = _grid(5)
    flat = verts[:, :2].copy()
    flat[12] = [0.9, 0.9]  # the centre vertex dragged over its neighbours: several folds
    area = uv.signed_uv_area(flat[faces])
    assert (area < 0).sum() >= 2
    fixed = np.zeros(25, bool)
    fixed[[0, 24]] = True
    out = uv.untangle(flat, faces, fixed)
    assert (uv.signed_uv_area(out[faces]) > 0).all()
    assert np.array_equal(np.delete(out, 12, 0), np.delete(flat, 12, 0))  # only the culprit moved


def test_flip_iuv_permutes_labels_and_maps_uv_through_the_table():
    iuv = np.zeros((2, 3, 3), np.uint8)
    iuv[0, 0] = (4, 10, 20)  # left hand at the left edge
    iuv[1, 2] = (2, 200, 30)  # torso front at the right edge
    out = flip_iuv(iuv, v1_uv_flip())
    assert tuple(out[0, 2]) == (3, 10, 20)  # right hand, uv kept
    assert tuple(out[1, 0]) == (2, 55, 30)  # version 1 torso: U -> 255 - U
    assert (out[0, 0] == 0).all() and (flip_iuv(out, v1_uv_flip()) == iuv).all()
    batch = np.stack([iuv, out])
    assert (flip_iuv(batch, v1_uv_flip()) == np.stack([out, iuv])).all()
    table = v1_uv_flip()
    table[3] = [[0.0, 1.0, 0.0], [-1.0, 0.0, 1.0]]  # onto the right hand: U' = V, V' = 1 - U
    table[2] = [[1.0, 0.0, 0.0], [0.0, -1.0, 1.0]]  # torso front: V -> 1 - V
    out = flip_iuv(iuv, table)
    assert tuple(out[0, 2]) == (3, 20, 245) and tuple(out[1, 0]) == (2, 200, 225)
    with pytest.raises(ValueError, match="uint8"):
        flip_iuv(iuv.astype(np.float32), table)
    with pytest.raises(ValueError, match="labels above 24"):
        flip_iuv(np.full((1, 1, 3), 25, np.uint8), table)
    with pytest.raises(ValueError, match=r"\(25, 2, 3\) table"):
        flip_iuv(iuv, table[:24])


@pytest.fixture(scope="module")
def built(template):
    """build_atlas on the template's own mesh, weights and joints (the builder's call)."""
    return build_atlas(template.vertices, template.faces, template.skin_matrix.toarray(), template.joint_template)


def _assert_atlas_figures(report: dict) -> None:
    assert atlas_failures(report) == []
    assert report["empty_parts"] == [] and report["disconnected_parts"] == []
    assert report["non_disc_parts"] == []
    assert sorted(report["parts"]) == list(range(1, 25))
    assert all(r["faces"] >= 100 for r in report["parts"].values())
    assert 0.0 <= report["uv_min"] and report["uv_max"] <= 1.0
    assert report["flipped_triangles"] == 0 and report["degenerate_triangles"] == 0
    assert report["mirror_error"] < 1e-4 and report["mirror_label_mismatches"] == 0
    assert report["distortion_mean_deg"] < DISTORTION_MEAN_BOUND_DEG
    assert report["distortion_p95_deg"] < DISTORTION_P95_BOUND_DEG
    for p, r in report["parts"].items():
        bound = HAND_P95_BOUND_DEG if p in (3, 4) else CURVED_PART_P95_BOUND_DEG if p in (5, 6, 23, 24) else LIMB_TORSO_P95_BOUND_DEG
        assert r["distortion_p95_deg"] < bound, (p, r["name"], r["distortion_p95_deg"])
        overlap_bound = HAND_OVERLAP_BOUND if p in (3, 4) else CURVED_OVERLAP_BOUND if p in (5, 6, 23, 24) else 0.0
        assert r["overlap"] <= overlap_bound, (p, r["name"], r["overlap"])


def test_atlas_failures_names_each_broken_bound():
    good = {"empty_parts": [], "disconnected_parts": [], "non_disc_parts": [], "uv_min": 0.02, "uv_max": 0.98,
            "flipped_triangles": 0, "degenerate_triangles": 0, "mirror_error": 3e-8, "mirror_label_mismatches": 0}  # fmt: skip
    assert atlas_failures(good) == []
    bad = dict(good, disconnected_parts=[7], uv_max=1.01, flipped_triangles=3, mirror_error=2e-4)
    lines = atlas_failures(bad)
    assert len(lines) == 4 and "[7] disconnected" in lines[0] and "3 flipped" in lines[2]


def test_template_build_atlas_figures(template, built):
    assert built.face_parts.shape == (len(template.faces),) and built.face_parts.dtype == np.uint8
    assert built.corner_uv.shape == (len(template.faces), 3, 2) and built.corner_uv.dtype == np.float32
    assert set(np.unique(built.face_parts)) == set(range(1, 25))
    _assert_atlas_figures(built.report)


def test_template_stored_atlas_figures(template):
    report = atlas_report(template.vertices, template.faces, template.face_parts, template.corner_uv,
                          template.vertex_flip, template.uv_flip)  # fmt: skip
    _assert_atlas_figures(report)
    assert (template.part_flip == PART_FLIP).all() and template.atlas_version == 2


def test_template_stores_what_build_atlas_gives(template, built):
    """Deterministic: the atlas stored by ``mocagen template build`` (another process, anny's
    dense weights) is the one build_atlas gives again from the template's own arrays."""
    assert (template.face_parts == built.face_parts).all()
    assert np.abs(template.corner_uv - built.corner_uv).max() < 1e-5
    assert (template.vertex_flip == built.vertex_flip).all()
    assert (template.uv_flip == built.uv_flip).all()


def test_template_parts_sit_where_densepose_puts_them(template, built):
    v, f, parts = template.vertices, template.faces, built.face_parts
    centre = v[f].mean(1)
    x, z = centre[:, 0], centre[:, 2]
    for p, name in enumerate(atlas.PART_NAMES[1:], start=1):
        m = parts == p
        if "left" in name:
            assert np.median(x[m]) > 0.02, name
        if "right" in name:
            assert np.median(x[m]) < -0.02, name
    assert np.median(z[parts == 2]) > np.median(z[parts == 1]) + 0.1  # torso front before back
    # a limb's front half lies on the +Z side of the plane through its bone (docs/template.md rule)
    joints = np.asarray(template.joint_template)
    for seg in atlas.SEGMENTS:
        if seg.split != "front_back" or seg.name == "torso":
            continue
        a, b = (joints[atlas.JOINT_INDEX[j]] for j in seg.axis)
        d = (b - a) / np.linalg.norm(b - a)
        n = np.array([0.0, 0.0, 1.0]) - d[2] * d
        n /= np.linalg.norm(n)
        back, front = (centre[parts == p] @ n for p in seg.parts)
        assert np.median(front) > np.median(back) + 0.03, seg.name
    top = centre[:, 1] > np.percentile(v[:, 1], 95)  # the top 5 % of the body is head
    assert np.isin(parts[top], (23, 24)).all()


def test_template_flip_iuv_matches_the_mirror_mesh(template, built):
    """An 'image' holding every skin corner's IUV at column c and its mirror corner's at
    W-1-c is its own horizontal flip, exactly, after 8-bit rounding."""
    faces = np.asarray(template.faces, np.int64)
    mirror, corner = atlas.mirror_corners(faces, built.vertex_flip)
    assert (mirror >= 0).all()
    n = len(faces) * 3
    i8 = np.repeat(built.face_parts, 3)
    uv8 = np.round(built.corner_uv.reshape(n, 2) * 255).astype(np.uint8)
    j = (mirror[:, None] * 3 + corner).ravel()  # mirror corner of each corner
    img = np.zeros((1, 2 * n, 3), np.uint8)
    img[0, :n, 0], img[0, :n, 1:] = i8, uv8
    img[0, n:][::-1] = np.concatenate([i8[j, None], uv8[j]], axis=1)
    diff = np.abs(flip_iuv(img, built.uv_flip).astype(int) - img.astype(int))
    assert diff[..., 0].max() == 0
    # U -> 255 - U (V likewise): rounding of 255 U and 255 (1 - U) may differ by one step at a tie
    assert diff[..., 1:].max() <= 1 and (diff[..., 1:] > 0).mean() < 0.01


def test_template_atlas_png(template, built, tmp_path):
    cv2 = pytest.importorskip("cv2")
    from mocagen.body.atlas_show import write_atlas_png

    path = write_atlas_png(template.vertices, template.faces, built.face_parts, built.corner_uv, tmp_path / "a.png")
    img = cv2.imread(str(path))
    assert img.shape == (660 + 880, 1320, 3)
    front = img[:660, :660]
    colours = {tuple(c) for c in front.reshape(-1, 3)[::7]}
    assert len(colours) > 24  # shaded part colours, not a blank canvas


def test_template_asymmetric_mesh_is_refused_unless_its_mirror_map_is_given(template, built):
    from mocagen.errors import TemplateError

    shifted = np.asarray(template.vertices, np.float64) + np.array([0.01, 0.0, 0.0])  # 1 cm off the mirror plane
    weights = template.skin_matrix.toarray()
    with pytest.raises(TemplateError, match="not left/right symmetric"):
        build_atlas(shifted, template.faces, weights, template.joint_template)
    again = build_atlas(shifted, template.faces, weights, template.joint_template, vertex_flip=built.vertex_flip)
    assert (again.face_parts == built.face_parts).all()
    assert np.abs(again.corner_uv - built.corner_uv).max() < 1e-5


def test_template_charts_follow_the_documented_layout(template, built):
    """The along coordinate (LAYOUT) grows with the 3D position along each part as LAYOUT
    says; both coordinates span [MARGIN, 1 - MARGIN]; the flip table of a left/right pair
    is one axis reflection or none, and of the torso V -> 1 - V."""
    faces = np.asarray(template.faces, np.int64)
    skin = atlas.skin_faces(faces)
    joints = np.asarray(template.joint_template)
    for p in range(1, 25):
        m = (built.face_parts == p) & skin
        along = (np.asarray(template.vertices)[faces[m]] @ part_direction(p, joints)).ravel()
        lay = LAYOUT[p]
        coord = built.corner_uv[m][..., 0 if lay.along == "U" else 1].ravel()
        assert lay.along_sign * np.corrcoef(along, coord)[0, 1] > 0.85, atlas.PART_NAMES[p]
        lo, hi = built.corner_uv[m].reshape(-1, 2).min(0), built.corner_uv[m].reshape(-1, 2).max(0)
        np.testing.assert_allclose(lo, MARGIN, atol=1e-5)
        np.testing.assert_allclose(hi, 1 - MARGIN, atol=1e-5)
    t = built.uv_flip
    assert (t[1] == t[2]).all() and t[2].tolist() == [[1, 0, 0], [0, -1, 1]]
    for p in range(3, 25):
        assert (np.abs(t[p, :, :2]) == np.eye(2)).all(), p  # no axis swap: along stays along
        assert (t[p] == t[PART_FLIP[p]]).all()


def test_rechart_turns_a_format_1_template_into_this_one(template, tmp_path):
    """A format-1 file (atlas version 1, V along every part) stays readable, names its
    version, and rechart gives back the current template bit for bit."""
    from mocagen.body.atlas import rechart
    from mocagen.body.template import load_template, save_template

    old = rechart(template, version=1)
    save_template(old, tmp_path / "template-v1.npz")
    with np.load(tmp_path / "template-v1.npz") as raw:
        assert int(raw["format_version"]) == 1 and "uv_flip" not in raw.files
    v1 = load_template(tmp_path / "template-v1.npz", verify=True)
    assert v1.atlas_version == 1 and (v1.uv_flip == v1_uv_flip()).all()
    assert (v1.face_parts == template.face_parts).all()  # the same parts, other charts
    assert np.abs(v1.corner_uv - template.corner_uv).max() > 0.5
    again = rechart(v1)
    assert again.atlas_version == 2 and again.content_hash == template.content_hash
    assert (again.corner_uv == template.corner_uv).all() and (again.uv_flip == template.uv_flip).all()
