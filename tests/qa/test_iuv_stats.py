"""Statistics of IUV person crops (mocagen.qa.iuv_stats) on hand-made frames with known answers."""

from __future__ import annotations

import numpy as np
import pytest

from mocagen.qa import iuv_stats


def frame(size: int = 96) -> np.ndarray:
    return np.zeros((size, size, 3), np.uint8)


def test_roughness_of_a_disc_a_staircase_and_a_comb():
    yy, xx = np.mgrid[0:96, 0:96]
    disc = (xx - 48) ** 2 + (yy - 48) ** 2 < 30**2
    assert iuv_stats.part_roughness(disc) == pytest.approx(1.0, abs=0.03)
    fine = (np.abs(xx - 48) + np.abs(yy - 48)) < 36  # a diamond: diagonal borders in 1-pixel steps
    coarse = (np.abs(xx // 3 * 3 + 1.5 - 48) + np.abs(yy // 3 * 3 + 1.5 - 48)) < 36  # in 3-pixel blocks
    r_fine, r_coarse = iuv_stats.part_roughness(fine), iuv_stats.part_roughness(coarse)
    assert r_fine < 1.05 and r_coarse > 1.2, (r_fine, r_coarse)
    comb = (xx > 20) & (xx < 60 + 3 * (yy % 2)) & (yy > 20) & (yy < 76)
    assert iuv_stats.part_roughness(comb) > 1.3
    sliver = (yy == 40) & (xx > 10) & (xx < 80)  # smoothing removes it: no figure
    assert iuv_stats.part_roughness(sliver) is None


def test_contacts_holes_stray_and_missing_parts():
    iuv = frame()
    iuv[10:50, 10:30, 0] = 2  # torso 40 x 20
    iuv[10:50, 30:40, 0] = 16  # upper arm beside it: 40 contacts
    iuv[60:70, 60:70, 0] = 2  # a second torso island of 100 px
    iuv[20:25, 15:20, 0] = 0  # an enclosed hole of 25 px
    c = iuv_stats.label_contacts(iuv[..., 0])
    assert c[2, 16] == c[16, 2] == 40 and np.array_equal(c, c.T)
    s = iuv_stats.measure_crop(iuv)
    assert s.pixels == 800 - 25 + 400 + 100 and s.holes == 25 and s.stray == 100
    summary = iuv_stats.summarize([s])
    assert summary["missing_small"] == 1.0  # no hand, foot or head half
    assert summary["hole_share"] == pytest.approx(25 / s.pixels) and summary["stray_share"] == pytest.approx(100 / s.pixels)
    assert summary["area_share"][0] == pytest.approx((775 + 100) / s.pixels)  # torso
    assert summary["area_share"][2] == pytest.approx(400 / s.pixels)  # upper arms


def test_left_right_crossings_and_uv_energy():
    iuv = frame()
    iuv[10:30, 10:20, 0] = 16  # right upper arm
    iuv[30:50, 10:20, 0] = 20  # right lower arm below it: 10 same-side contacts
    iuv[10:30, 40:50, 0] = 15  # left upper arm
    iuv[30:50, 40:50, 0] = 20  # a right lower arm under the left upper arm: 10 crossings
    iuv[..., 1] = np.where(iuv[..., 0] > 0, np.arange(96)[None, :] * 2, 0).astype(np.uint8)  # U linear: no curvature
    s = iuv_stats.summarize([iuv_stats.measure_crop(iuv)])
    assert s["lr_cross"] == pytest.approx(0.5)
    assert s["uv_hf_u"] == 0.0
    rng = np.random.default_rng(0)
    noisy = iuv.copy()
    fg = noisy[..., 0] > 0
    noisy[fg, 1] = np.clip(noisy[fg, 1] + rng.normal(0, 4, fg.sum()), 0, 255).astype(np.uint8)
    assert iuv_stats.summarize([iuv_stats.measure_crop(noisy)])["uv_hf_u"] > 8.0  # ~ 4 * 2.7 for white noise


def test_comparison_table_says_which_set_is_closer():
    a, b = frame(), frame()
    a[10:80, 30:60, 0] = 2
    b[10:80, 30:60, 0] = 2
    b[10:20, 40:50, 0] = 23  # b has a head half, a has none
    sets = {"real": iuv_stats.measure_set([b]), "clean": iuv_stats.measure_set([a]), "corrupted": iuv_stats.measure_set([b])}
    table = iuv_stats.compare(sets)
    assert table["corrupted"]["area_l1"] == 0.0 < table["clean"]["area_l1"]
    assert iuv_stats.closer(table, "missing_small") and not iuv_stats.closer(table, "hole_share")
    text = iuv_stats.format_table(table)
    assert "| small parts missing (hands, feet, head halves) | 0.833 | 1.000 | 0.833 | yes |" in text
