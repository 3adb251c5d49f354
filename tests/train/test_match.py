"""mocagen match: k-D tree correspondences on IUV images rendered from a template."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from click.testing import CliRunner

from mocagen.body.template import save_template
from mocagen.shards.reader import open_dataset
from mocagen.train.match import Matcher, template_iuv_points


def _frames(root, n=3):
    test = open_dataset(root)["test"]
    return [test.read(i, ["iuv", "face_id", "barycentric"]) for i in range(n)]


def test_iuv_points_cover_every_vertex_of_a_face(synth_template):
    pts, verts = template_iuv_points(synth_template)
    assert set(np.unique(verts)) == set(np.unique(synth_template.faces))
    assert pts[:, 0].min() >= 1 and pts[:, 0].max() <= 24 and 0 <= pts[:, 1:].min() and pts[:, 1:].max() <= 1


def test_matches_stay_in_part_and_within_tau(fake_dataset, synth_template):
    m = Matcher(synth_template, tau=0.05)
    part_of_vertex = {}
    for f, p in zip(synth_template.faces.ravel(), np.repeat(synth_template.face_parts, 3), strict=True):
        part_of_vertex.setdefault(int(f), set()).add(int(p))
    for fr in _frames(fake_dataset):
        res = m.match(fr["iuv"])
        fg = int((fr["iuv"][..., 0] > 0).sum())
        assert res.people >= 1 and res.accepted and len(res.vertices) >= 0.9 * fg * 0.5
        assert (res.distances <= 0.05).all()
        labels = fr["iuv"][res.pixels[:, 1], res.pixels[:, 0], 0]
        assert all(int(lab) in part_of_vertex[int(v)] for lab, v in zip(labels, res.vertices, strict=True))


def test_real_template_matches_land_near_the_true_surface(template, tmp_path_factory):
    from train_fakes import write_fake_dataset

    root = write_fake_dataset(tmp_path_factory.mktemp("m_real"), template, {"test": 1}, frames=1, size=128)
    fr = _frames(root, 1)[0]
    res = Matcher(template, tau=0.05).match(fr["iuv"])
    assert res.accepted
    fid = fr["face_id"][res.pixels[:, 1], res.pixels[:, 0]]
    bc = fr["barycentric"][res.pixels[:, 1], res.pixels[:, 0]].astype(np.float64)
    true = np.einsum("nk,nkc->nc", bc, template.vertices[template.faces[fid]])
    err = np.linalg.norm(template.vertices[res.vertices] - true, axis=1)
    assert np.median(err) < 0.03, np.median(err)  # rest-pose metres


def test_saliency_keeps_the_central_person_and_rejects_small(fake_dataset, synth_template):
    iuv = _frames(fake_dataset, 1)[0]["iuv"]
    big = np.zeros((192, 192, 3), np.uint8)
    big[64:128, 64:128] = iuv  # central person
    small = cv2.resize(iuv, (24, 24), interpolation=cv2.INTER_NEAREST)
    big[0:24, 0:24] = small  # a small one in the corner
    res = Matcher(synth_template, tau=0.05).match(big)
    assert res.people >= 2
    ys = res.pixels[:, 1]
    assert ys.min() >= 64  # only the central person's pixels
    tiny = np.zeros_like(big)
    tiny[0:24, 0:24] = small
    out = Matcher(synth_template, tau=0.05).match(tiny)
    assert not out.accepted and len(out.vertices) < 200
    with pytest.raises(ValueError):
        Matcher(synth_template, tau=0.5)


def test_cli_match(fake_dataset, synth_template, tmp_path):
    from mocagen.cli.match import match

    tpl = tmp_path / "t.npz"
    save_template(synth_template, tpl)
    png = tmp_path / "a.png"
    cv2.imwrite(str(png), _frames(fake_dataset, 1)[0]["iuv"])
    res = CliRunner().invoke(match, [str(png), "--template", str(tpl), "--out", str(tmp_path / "m"), "--json"])
    assert res.exit_code == 0, res.output
    assert '"accepted": true' in res.output
    z = np.load(tmp_path / "m" / "a.match.npz")
    assert z["pixels"].shape[1] == 2 and len(z["vertices"]) == len(z["pixels"]) >= 200
    bad = tmp_path / "bad.png"
    cv2.imwrite(str(bad), np.full((8, 8, 3), 200, np.uint8))
    res = CliRunner().invoke(match, [str(bad), "--template", str(tpl)])
    assert res.exit_code != 0 and "part labels 0..24" in str(res.exception)
    assert res.stdout == ""  # the table's header comes after the first image is read
    res = CliRunner().invoke(match, [str(png), str(bad), "--template", str(tpl)])
    assert res.stdout.splitlines()[0].split() == ["image", "people", "saliency", "pairs", "status"]
    assert len(res.stdout.splitlines()) == 2 and "part labels 0..24" in str(res.exception)


def test_a_template_of_atlas_version_1_is_refused(synth_template):
    """DensePose output follows DensePose's chart layout; charts of version 1 would pair its
    pixels with the wrong vertices."""
    import dataclasses

    from mocagen.errors import TemplateError

    old = dataclasses.replace(synth_template, atlas_version=1)
    with pytest.raises(TemplateError, match="atlas version 1, expected 2"):
        Matcher(old, tau=0.05)
