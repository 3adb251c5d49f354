"""Per-body grounding (body.ground): every body shape keeps its soles on the floor at
contact frames, and its airborne frames keep the mean body's foot clearance."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mocagen.body.ground import contact_frames, ground_clip, sole_points, sole_vertices
from mocagen.body.lbs import ShapedBody


@pytest.fixture(scope="module")
def clips(template, tmp_path_factory: pytest.TempPathFactory) -> dict[str, object]:
    from mocagen.motion.synth import write_synth_clips
    from mocagen.retarget.cache import retarget_file

    out = tmp_path_factory.mktemp("synth")
    return {Path(p).stem: retarget_file(p, template, use_cache=False) for p in write_synth_clips(out)}


def _bodies(template) -> list[ShapedBody]:  # type: ignore[no-untyped-def]
    rng = np.random.default_rng(5)
    betas = [np.eye(50, dtype=np.float32)[0] * s for s in (-2.5, 2.5)] + [rng.normal(0, 1.5, 50).astype(np.float32) for _ in range(4)]
    return [ShapedBody(template, b) for b in betas]


def test_sole_vertices_are_the_feet_bottoms(template) -> None:
    soles = sole_vertices(template)
    y = np.asarray(template.vertices)[soles, 1]
    assert 200 <= len(soles) <= 3000, len(soles)
    assert y.max() - np.asarray(template.vertices)[:, 1].min() <= 0.015 + 1e-6
    x = np.asarray(template.vertices)[soles, 0]
    assert (x > 0).sum() > 0.4 * len(soles) and (x < 0).sum() > 0.4 * len(soles)  # both feet


def test_every_body_is_grounded_at_contacts(template, clips) -> None:
    soles, mean = sole_vertices(template), ShapedBody(template, None)
    before, after, n_contacts = [], [], 0
    for clip in clips.values():
        th, tr = clip.theta, clip.root_translation
        for body in _bodies(template):
            raw = sole_points(body, soles, th, tr)
            on_raw = contact_frames(sole_points(mean, soles, th, tr), 30.0)
            before.append(np.abs(raw[on_raw, 1]).max() if on_raw.any() else 0.0)
            p = sole_points(body, soles, th, ground_clip(body, mean, soles, th, tr, 30.0))
            on = contact_frames(p, 30.0)
            n_contacts += int(on.sum())
            after.append(np.abs(p[on, 1]).max() if on.any() else 0.0)
    assert max(before) > 0.015, max(before)  # the short and the tall body float / sink by > 1.5 cm
    assert max(after) < 0.002, max(after)  # within 2 mm after grounding (bound: 1 cm)
    assert n_contacts > 0.5 * sum(len(c.theta) for c in clips.values()) * 6


def test_a_jump_keeps_its_flight(template, clips) -> None:
    """In the air the grounded body's soles follow the mean body's height (within 1 cm)."""
    soles, mean = sole_vertices(template), ShapedBody(template, None)
    clip = clips["jump"]
    th, tr = clip.theta, clip.root_translation
    h_mean = sole_points(mean, soles, th, tr)[:, 1]
    assert h_mean.max() > 0.15  # it does leave the ground
    for body in _bodies(template):
        h = sole_points(body, soles, th, ground_clip(body, mean, soles, th, tr, 30.0))[:, 1]
        air = h_mean > 0.05
        assert np.abs(h[air] - h_mean[air]).max() < 0.01
        assert h.min() > -0.01  # never through the floor


def test_horizontal_path_and_mean_body_unchanged(template, clips) -> None:
    soles, mean = sole_vertices(template), ShapedBody(template, None)
    clip = clips["walk"]
    for body in (mean, *_bodies(template)[:2]):
        g = ground_clip(body, mean, soles, clip.theta, clip.root_translation, 30.0)
        assert np.array_equal(g[:, [0, 2]], np.asarray(clip.root_translation, np.float64)[:, [0, 2]])
    g = ground_clip(mean, mean, soles, clip.theta, clip.root_translation, 30.0)
    assert np.abs(g[:, 1] - clip.root_translation[:, 1]).max() < 0.02  # the mean body moves < 2 cm


def _many_bodies(template) -> list[ShapedBody]:  # type: ignore[no-untyped-def]
    """The +-2.5 extremes of the first 5 components and 12 bodies from N(0, 1.5)."""
    rng = np.random.default_rng(20191027)
    betas = [np.eye(50, dtype=np.float32)[k] * s for k in range(5) for s in (-2.5, 2.5)]
    betas += [rng.normal(0, 1.5, 50).astype(np.float32) for _ in range(12)]
    return [ShapedBody(template, b) for b in betas]


def _worst_contact(template, clips) -> tuple[float, int, str]:  # type: ignore[no-untyped-def]
    """Largest |sole height| over every contact frame of every (clip, body), counted by
    each grounded body's own soles as `validate` counts them; the contact count; where.
    Asserts that no frame of any grounded body has its sole under the floor (> 0.01 mm)."""
    soles, mean = sole_vertices(template), ShapedBody(template, None)
    worst, n, where = 0.0, 0, ""
    for name, clip in clips.items():
        th, tr = clip.theta, clip.root_translation
        for k, body in enumerate(_many_bodies(template)):
            p = sole_points(body, soles, th, ground_clip(body, mean, soles, th, tr, 30.0))
            assert p[:, 1].min() > -1e-5, (name, k, int(np.argmin(p[:, 1])), float(p[:, 1].min()))
            on = contact_frames(p, 30.0)
            n += int(on.sum())
            if on.any() and np.abs(p[on, 1]).max() > worst:
                worst, where = float(np.abs(p[on, 1]).max()), f"{name} body {k} frame {int(np.argmax(np.abs(p[:, 1]) * on))}"
    return worst, n, where


def test_grounded_at_every_contact_builtin_and_generated(template, clips, tmp_path: Path) -> None:
    from mocagen.motion.synth import write_generated
    from mocagen.retarget.cache import retarget_file

    generated = {p.stem: retarget_file(p, template, use_cache=False) for p in write_generated(tmp_path, 40, 3)}
    worst, n, where = _worst_contact(template, {**clips, **generated})
    assert len(generated) == 40 and n > 10_000, n
    assert worst < 0.002, (worst, where)  # validate's gt.grounding bound: 1 cm


def test_grounded_at_every_contact_shared_files(template, shared_motion: Path) -> None:
    from mocagen.retarget.cache import retarget_file

    files = [p for p in sorted(shared_motion.glob("*/*/*")) if p.suffix.lower() in (".bvh", ".fbx")
             and "expected_failure" not in p.parts and p.name != "sinusoidal.bvh"]  # fmt: skip
    clips = {p.relative_to(shared_motion).as_posix(): retarget_file(p, template, use_cache=False) for p in files}
    worst, n, where = _worst_contact(template, clips)
    assert len(clips) >= 20 and n > 1_000, (len(clips), n)
    assert worst < 0.002, (worst, where)
