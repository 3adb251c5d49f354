"""Charts checked against DensePose, not against ourselves: along-axis statistics of built
frames against the figures measured on DensePose's own images, and DensePose's texture
atlas painted onto built frames (chart regions where DensePose's lie). The files come from
../shared/data/densepose (CC BY-NC 4.0, never copied into the repository)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mocagen.qa import chart_stats

DENSEPOSE = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "densepose"
FRONT_AZ, BACK_AZ = (0, 25, -25), (180, 155, -155)


@pytest.fixture(scope="module")
def densepose() -> Path:
    if not (DENSEPOSE / "texture_from_SURREAL.png").is_file():
        pytest.skip(f"DensePose's files not found at {DENSEPOSE}")
    return DENSEPOSE


def test_reference_table_is_what_densepose_files_give(densepose):
    """The committed figures are reproduced from DensePose's files by the same code."""
    assert chart_stats.measure_densepose(densepose) == chart_stats.load_reference()


def test_reference_says_what_densepose_charts_mean():
    """U along torso, legs, arms and feet, V along hands and head; 24 parts, each seen on
    at least one person of the real estimate."""
    ref = chart_stats.consensus(chart_stats.load_reference())
    assert sorted(ref) == list(range(1, 25))
    along_v = {p for p, r in ref.items() if r["along"] == "V"}
    assert along_v == {3, 4, 23, 24}
    grows = {p for p, r in ref.items() if chart_stats.along_sign(r) > 0}
    assert grows == {1, 2, 3, 4, 5, 7, 8, 13, 14, 15, 16, 17, 18, 21, 22, 23, 24}


def test_compare_names_the_part_and_what_differs():
    ref = {7: {"along": "U", "corr_u": 0.98, "corr_v": -0.3, "across": -0.8, "u_range": [0.1, 0.9],
               "v_range": [0.2, 0.8], "around_range": [0.5, 0.9]}}  # fmt: skip
    same = {7: dict(ref[7], across=-0.9, v_range=[0.3, 0.95])}
    assert chart_stats.compare_to_reference(same, ref) == []
    swapped = {7: dict(ref[7], corr_u=0.05, corr_v=0.99)}
    assert chart_stats.compare_to_reference(swapped, ref)[0].startswith("part 7: U along with corr +0.98")
    mirrored = {7: dict(same[7], across=0.9)}
    assert "across" in chart_stats.compare_to_reference(mirrored, ref)[0]
    short = {7: dict(same[7], u_range=[0.1, 0.5])}
    assert "covers 0.10..0.50 along" in chart_stats.compare_to_reference(short, ref)[0]


@pytest.mark.gl
def test_built_frames_agree_with_densepose_on_every_part(template, gl_context):
    from mocagen.qa.chart_frames import chart_check

    columns, failures = chart_check(template)
    assert sorted(columns["built"]) == list(range(1, 25))  # every part shows in the built frames
    assert failures == []
    for p, row in columns["built"].items():
        key = "corr_u" if row["along"] == "U" else "corr_v"
        assert abs(row[key]) > 0.9, (p, row)


@pytest.mark.gl
def test_version_1_charts_fail_the_comparison(template, gl_context):
    """The check can fail: the older charts (V along every part) miss on 20 parts or more."""
    from mocagen.body.atlas import rechart
    from mocagen.qa.chart_frames import chart_check

    _, failures = chart_check(rechart(template, version=1))
    assert len({line.split(":")[0] for line in failures}) >= 20


def _painted_figures(iuv: np.ndarray, atlas: np.ndarray) -> dict[str, float]:
    """Colour statistics of one painted frame: head brightness (B+G+R), share of the front
    torso showing the print (green over red), and the print's and the jeans' height on the
    front torso (0 top, 1 bottom)."""
    from mocagen.qa.texture import paint_iuv

    img = paint_iuv(iuv, atlas).astype(np.float64)
    labels = iuv[..., 0]
    head, front = np.isin(labels, (23, 24)), labels == 2
    green = img[..., 1] > img[..., 2] + 20  # BGR
    dark = img.sum(-1) < 150
    rows = np.nonzero(front)[0]

    def height(mask: np.ndarray) -> float:
        y = np.nonzero(front & mask)[0]
        return float((y.mean() - rows.min()) / (rows.max() - rows.min())) if len(y) else np.nan

    return {"head": float(img[head].sum(-1).mean()), "print": float((front & green).sum() / max(front.sum(), 1)),
            "print_height": height(green), "jeans_height": height(dark)}  # fmt: skip


@pytest.mark.gl
def test_densepose_atlas_lands_where_densepose_puts_it(template, gl_context, densepose):
    """Painted with DensePose's texture atlas, built frames look like DensePose's own exact
    example painted the same way: the face on the front of the head (back views: hair),
    the shirt print on the front torso, upright (print high, jeans low)."""
    import cv2

    from mocagen.qa.chart_frames import AZIMUTHS_DEG, render_chart_frames
    from mocagen.qa.texture import load_texture_atlas

    atlas = load_texture_atlas(densepose / "texture_from_SURREAL.png")
    theirs = _painted_figures(cv2.imread(str(densepose / "synth_UV_example.png")), atlas)
    # DensePose's example, frontal: face 477, print 1.9 % of the front torso, print at 0.24, jeans at 0.63
    assert theirs["head"] > 420 and theirs["print"] > 0.01
    assert theirs["print_height"] < 0.4 and theirs["jeans_height"] > 0.55
    frames = render_chart_frames(template)[: len(AZIMUTHS_DEG)]  # rest pose
    ours = {az: _painted_figures(f, atlas) for az, f in zip(AZIMUTHS_DEG, frames, strict=True)}
    front = [ours[az] for az in FRONT_AZ]
    back = [ours[az] for az in BACK_AZ]
    # measured: face 489-502 from the front, hair 329-349 from behind
    assert min(f["head"] for f in front) > max(b["head"] for b in back) + 80
    assert all(abs(f["head"] - theirs["head"]) < 60 for f in front)
    # measured: print 1.7-2.0 % of the front torso at height 0.20-0.22; jeans at 0.81-0.89
    assert all(f["print"] > 0.01 and f["print_height"] < 0.4 and f["jeans_height"] > 0.55 for f in front)
    assert all(b["print"] == 0.0 for b in back)  # the torso back shows no print


def _foot_figures(iuv: np.ndarray, person: np.ndarray) -> dict[int, tuple[float, float]]:
    """Per foot (5 left, 6 right) of one person: (corr of V with the image column, median V)."""
    out = {}
    for p in (5, 6):
        m = person & (iuv[..., 0] == p)
        if m.sum() >= 100:
            v = iuv[..., 2][m].astype(np.float64)
            out[p] = (float(np.corrcoef(v, np.nonzero(m)[1])[0, 1]), float(np.median(v) / 255.0))
    return out


@pytest.mark.gl
def test_feet_seen_from_the_front_read_like_densepose_feet(template, gl_context, densepose):
    """The front of a foot, as DensePose's frontal people show it: V rises towards the
    outer side (with the image column on the left foot, against it on the right) and lies
    in the chart's upper half. DensePose's frontal people (front torso only, both feet
    shown): corr +0.98 / -0.74, median V 0.64 / 0.71; built rest pose from the front:
    +0.67 / -0.67, 0.73."""
    import cv2

    from mocagen.qa.chart_frames import AZIMUTHS_DEG, render_chart_frames

    iuv = cv2.imread(str(densepose / "demo_im_IUV.png"))
    inds = cv2.imread(str(densepose / "demo_im_INDS.png"), cv2.IMREAD_GRAYSCALE)
    theirs = []
    for k in np.unique(inds)[1:]:
        person = inds == k
        front, back = (int((person & (iuv[..., 0] == t)).sum()) for t in (2, 1))
        feet = _foot_figures(iuv, person)
        if front > 1000 and back < 100 and len(feet) == 2:
            theirs.append(feet)
    assert len(theirs) >= 1
    frame = render_chart_frames(template)[AZIMUTHS_DEG.index(0)]  # rest pose, from the front
    ours = _foot_figures(frame, frame[..., 0] > 0)
    for feet in [*theirs, ours]:
        assert feet[5][0] > 0.5 and feet[6][0] < -0.5, feet
        assert all(0.55 < feet[p][1] < 0.85 for p in (5, 6)), feet
