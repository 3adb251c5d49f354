import zipfile

import numpy as np
import pytest

from mocagen.body.template import FORMAT_VERSION, load_template, save_template
from mocagen.errors import TemplateError


def test_fields_shapes_and_invariants(template):
    t = template
    V, F = t.num_vertices, len(t.faces)
    assert 10_000 < V < 20_000 and F > 20_000
    assert t.shape_dirs.shape == (50, V, 3) and t.num_betas == 50
    assert np.all(np.diff(t.shape_std) <= 1e-9)  # components sorted by variance
    assert np.abs(t.skin_weights.sum(1) - 1).max() < 1e-5
    assert set(np.unique(t.face_parts)) == set(range(1, 25))
    assert t.corner_uv.min() >= 0 and t.corner_uv.max() <= 1
    assert np.allclose(t.joint_template[0], 0.0, atol=1e-9)  # root on the ground under the pelvis
    # every fitted body has its soles on y = 0; their mean lies within a few mm of it
    assert 0.0 <= t.vertices[:, 1].min() < 0.005
    assert t.lsp14_regressor.shape == (14, V) and t.coco17_regressor.shape == (17, V)
    assert np.allclose(np.asarray(t.lsp14_regressor.sum(1)).ravel(), 1, atol=1e-5)
    assert np.allclose(np.asarray(t.coco17_regressor.sum(1)).ravel(), 1, atol=1e-5)
    assert np.array_equal(t.vertex_flip[t.vertex_flip], np.arange(V)) or (t.vertex_flip[t.vertex_flip] != np.arange(V)).sum() < 20


def test_stature_and_facing(template):
    v = template.vertices
    stature = v[:, 1].max() - v[:, 1].min()
    assert 1.55 < stature < 1.85
    nose = template.coco17_regressor[0] @ v
    assert float(np.asarray(nose).ravel()[2]) > float(template.joint_template[20, 2])  # nose in front of the head joint (+Z)
    lw, rw = template.joint_template[26], template.joint_template[27]
    assert lw[0] > 0.15 and rw[0] < -0.15  # person's left is +X


def test_round_trip_and_hash(template, tmp_path):
    p = tmp_path / "t.npz"
    digest = save_template(template, p)
    assert digest == template.content_hash
    again = load_template(p, verify=True)
    assert again.content_hash == template.content_hash
    assert np.array_equal(again.faces, template.faces)


def test_missing_damaged_and_wrong_version(tmp_path, template):
    with pytest.raises(TemplateError, match="mocagen template build"):
        load_template(tmp_path / "none.npz")
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"\x89PNG\r\n\x1a\n" + b"0" * 100)
    with pytest.raises(TemplateError, match="bad.npz: not a readable template"):
        load_template(bad)
    p = tmp_path / "v.npz"
    save_template(template, p)
    with np.load(p) as z:
        data = {k: z[k] for k in z.files}
    data["format_version"] = np.array(FORMAT_VERSION + 1)
    np.savez(p, **data)
    with pytest.raises(TemplateError, match=f"format_version {FORMAT_VERSION + 1}"):
        load_template(p)
    data["format_version"] = np.array(FORMAT_VERSION)
    data["vertices"] = data["vertices"] + 1e-3
    np.savez(p, **data)
    with pytest.raises(TemplateError, match="hash mismatch"):
        load_template(p, verify=True)
    assert zipfile.is_zipfile(p)


def test_shipped_template_is_the_pinned_file(template) -> None:  # type: ignore[no-untyped-def]
    from mocagen.body.template import (
        SHIPPED_TEMPLATE_HASH,
        SHIPPED_TEMPLATE_SHA256,
        load_template,
        shipped_template_path,
    )
    from mocagen.files import sha256_file

    path = shipped_template_path()
    assert path.parent.name == "data" and path.parent.parent.name == "mocagen"
    assert sha256_file(path) == SHIPPED_TEMPLATE_SHA256
    assert load_template(path, verify=True).content_hash == SHIPPED_TEMPLATE_HASH == template.content_hash


def test_compare_templates_reports_micrometres(template) -> None:  # type: ignore[no-untyped-def]
    import dataclasses

    import numpy as np

    from mocagen.body.check import compare_templates

    same = compare_templates(template, template)
    assert same.ok and [c.value for c in same.checks[1:4]] == [0.0, 0.0, 0.0]
    dirs = template.shape_dirs.copy()
    dirs[7] *= -1  # a PCA component's sign is arbitrary: not a difference
    dirs[3, 100, 1] += 40e-6
    verts = template.vertices.copy()
    verts[5, 0] += 30e-6
    moved = dataclasses.replace(template, vertices=verts, shape_dirs=dirs)
    r = compare_templates(moved, template)
    by_name = {c.name: c for c in r.checks}
    assert by_name["max vertex difference (um)"].value == pytest.approx(30.0, abs=0.5)
    assert not by_name["max vertex difference (um)"].ok  # 20 um tolerance
    assert by_name["max shape-direction difference (um)"].value == pytest.approx(40.0, abs=0.5)
    assert by_name["max shape-direction difference (um)"].ok  # 50 um tolerance
    assert not r.ok and np.argmax(r.figures["shape_direction_difference_um"]) == 3
