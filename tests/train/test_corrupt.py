"""DensePose-like corruption (mocagen.train.corrupt): determinism, what each stage does and
nothing else, its speed, the statistics moving toward DensePose's real estimate, the
``augment.densepose`` config and the data pipeline, ``evaluate --corrupt densepose``."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from train_fakes import train_tiny

from mocagen.errors import RecipeError
from mocagen.qa import iuv_stats
from mocagen.train.corrupt import FRONT_BACK, LEFT_RIGHT, LIMB_PARTS, CorruptionParams, corrupt_iuv
from mocagen.train.densepose_io import crop_person, read_iuv_people, select_people

DENSEPOSE = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "densepose"
SMOKE = Path(__file__).resolve().parents[2] / "recipes" / "smoke.yaml"
MOCAGEN = str(Path(sys.executable).with_name("mocagen"))
# every stage off; a test switches on the one it looks at
OFF = dict(second_prob=0.0, truncate_prob=0.0, jitter_px=0.0, lr_swap_prob=0.0, drop_prob=0.0, swap_prob=0.0,
           encroach_prob=0.0, hole_prob=0.0, uv_noise=0.0, uv_pixel_noise=0.0)  # fmt: skip
PIXELS = dict(OFF, box_px=0, box_margin=0.0)  # and no grid: pixel-for-pixel comparisons
# (label, x0, y0, x1, y1) as shares of the frame: a frontal person, right side on the image's left
_RECTS = [
    (2, 0.40, 0.25, 0.60, 0.55), (16, 0.31, 0.25, 0.40, 0.40), (15, 0.60, 0.25, 0.69, 0.40),
    (22, 0.31, 0.40, 0.40, 0.52), (21, 0.60, 0.40, 0.69, 0.52), (3, 0.32, 0.52, 0.39, 0.57),
    (4, 0.61, 0.52, 0.68, 0.57), (9, 0.41, 0.55, 0.495, 0.72), (10, 0.505, 0.55, 0.59, 0.72),
    (13, 0.41, 0.72, 0.495, 0.88), (14, 0.505, 0.72, 0.59, 0.88), (6, 0.40, 0.88, 0.495, 0.92),
    (5, 0.505, 0.88, 0.60, 0.92),
]  # fmt: skip


def person(size: int = 224) -> np.ndarray:
    """(size, size, 3) uint8 IUV of a drawn person: rectangles for torso and limbs, an
    ellipse split into the two head halves; U runs across each part, V down it."""
    iuv = np.zeros((size, size, 3), np.uint8)
    yy, xx = np.mgrid[0:size, 0:size] + 0.5
    for label, x0, y0, x1, y1 in _RECTS:
        m = (xx >= x0 * size) & (xx < x1 * size) & (yy >= y0 * size) & (yy < y1 * size)
        iuv[m, 0] = label
        iuv[m, 1] = np.clip((xx[m] / size - x0) / (x1 - x0) * 255, 0, 255).astype(np.uint8)
        iuv[m, 2] = np.clip((yy[m] / size - y0) / (y1 - y0) * 255, 0, 255).astype(np.uint8)
    head = ((xx / size - 0.5) / 0.06) ** 2 + ((yy / size - 0.17) / 0.075) ** 2 < 1
    iuv[head, 0] = np.where(xx[head] < size / 2, 23, 24)
    iuv[head, 1] = np.clip((xx[head] / size - 0.44) / 0.12 * 255, 0, 255).astype(np.uint8)
    iuv[head, 2] = np.clip((yy[head] / size - 0.095) / 0.15 * 255, 0, 255).astype(np.uint8)
    return iuv


def run(iuv: np.ndarray, seed: int = 0, **params: object) -> np.ndarray:
    return corrupt_iuv(iuv, np.random.default_rng(seed), CorruptionParams(**params))  # type: ignore[arg-type]


def bbox(mask: np.ndarray) -> np.ndarray:
    ys, xs = np.nonzero(mask)
    return np.array([xs.min(), ys.min(), xs.max() + 1, ys.max() + 1])


# ------------------------------------------------------------------ determinism, layout


def test_same_seed_same_frame_and_the_input_untouched():
    iuv = person()
    before = iuv.copy()
    a, b, c = run(iuv, 3), run(iuv, 3), run(iuv, 4)
    assert np.array_equal(iuv, before)
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    assert a.dtype == np.uint8 and a.shape == iuv.shape and a[..., 0].max() <= 24
    assert not a[a[..., 0] == 0].any()  # background all zero
    assert (a[..., 0] != iuv[..., 0]).mean() > 0.005  # the defaults change the frame
    assert not run(np.zeros_like(iuv)).any()


def test_switching_a_stage_off_leaves_the_other_stages_draws():
    """Each stage has its own generator: U, V noise does not move the truncation's cut."""
    iuv = person()
    for seed in range(4):
        cut = run(iuv, seed, **dict(PIXELS, truncate_prob=1.0))
        noisy = run(iuv, seed, **dict(PIXELS, truncate_prob=1.0, uv_pixel_noise=3.0))
        assert np.array_equal(cut[..., 0], noisy[..., 0])
        fg = cut[..., 0] > 0
        assert np.abs(cut[fg, 1:].astype(int) - noisy[fg, 1:]).mean() > 1.5


# ------------------------------------------------------------------ each stage


def test_grid_removes_detail_finer_than_a_cell_and_smooths_jagged_borders():
    iuv = person()
    iuv[60:120, 100, 0] = 19  # a 1-px line of another part on the torso
    torso = iuv[..., 0] == 2
    jag = np.zeros_like(torso)
    jag[:, 89:91] = True
    jag[::2] = False  # a comb along the torso's right border: every other row 2 px wider
    iuv[jag & ~torso & (np.arange(224)[:, None] > 60) & (np.arange(224)[:, None] < 120), 0] = 2
    off = run(iuv, **dict(OFF, box_px=0))
    grid = run(iuv, **dict(OFF, box_px=28, native_px=(0.0, 0.0)))
    assert (off[..., 0] == 19).sum() == (iuv[..., 0] == 19).sum() == 60
    assert (grid[..., 0] == 19).sum() == 0  # 1 px of a 5.3 px cell: gone
    rough_clean = iuv_stats.part_roughness(iuv[..., 0] == 2)
    rough_grid = iuv_stats.part_roughness(run(iuv, **OFF)[..., 0] == 2)  # DensePose's 112 grid, blurred scores
    assert rough_clean > 1.4 and rough_grid < 1.1, (rough_clean, rough_grid)  # measured 1.56 -> 1.02


def test_coarser_grid_loses_more_of_the_small_parts():
    iuv = person()
    hands = {box: sum(int((run(iuv, **dict(OFF, box_px=box, native_px=(0.0, 0.0)))[..., 0] == p).sum()) for p in (3, 4))
             for box in (112, 56, 28)}  # fmt: skip
    clean = int(np.isin(iuv[..., 0], (3, 4)).sum())
    assert clean * 0.9 < hands[112] and hands[28] < hands[56] < hands[112] and hands[28] < 0.2 * clean, (clean, hands)


def test_drop_removes_hands_feet_and_head_halves_only():
    iuv = person()
    out = run(iuv, 1, **dict(PIXELS, drop_prob=1.0))
    assert not np.isin(out[..., 0], (3, 4, 5, 6)).any()
    kept = [int(((iuv[..., 0] == h) & (out[..., 0] == h)).sum() == (iuv[..., 0] == h).sum()) for h in (23, 24)]
    assert sum(kept) == 1  # one head half went, into the other or the background
    rest = ~np.isin(iuv[..., 0], (0, 3, 4, 5, 6, 23, 24))
    assert np.array_equal(out[rest], iuv[rest])


def test_swaps_change_labels_only_between_partner_parts():
    iuv = person()
    fg = iuv[..., 0] > 0
    for seed in range(3):
        out = run(iuv, seed, **dict(PIXELS, swap_prob=1.0, swap_share=0.15))
        a, b = iuv[..., 0].astype(int), out[..., 0].astype(int)
        changed = a != b
        assert 0.03 < changed[fg].mean() < 0.4
        ok = (b == FRONT_BACK[a]) | (b == LEFT_RIGHT[a])
        assert ok[changed].all() and not changed[~fg].any()
        assert np.array_equal(out[..., 1:], iuv[..., 1:])  # U, V untouched


def test_left_right_swap_exchanges_one_whole_limb():
    iuv = person()
    arms, legs = (set(p.tolist()) for p in LIMB_PARTS)
    seen = set()
    for seed in range(8):
        out = run(iuv, seed, **dict(PIXELS, lr_swap_prob=1.0))
        a, b = iuv[..., 0].astype(int), out[..., 0].astype(int)
        changed = a != b
        assert (b[changed] == LEFT_RIGHT[a[changed]]).all()
        parts = set(np.unique(a[changed]).tolist())
        assert parts <= arms or parts <= legs
        limb = arms if parts <= arms else legs
        assert np.isin(a, sorted(limb)).sum() == changed.sum()  # all of it, both sides
        seen.add("arm" if limb is arms else "leg")
    assert seen == {"arm", "leg"}


def test_encroachment_moves_borders_between_parts_only():
    iuv = person()
    out = run(iuv, 2, **dict(PIXELS, encroach_prob=1.0, encroach_px=2))
    a, b = iuv[..., 0], out[..., 0]
    assert np.array_equal(a > 0, b > 0)  # the silhouette stays
    changed = a != b
    assert changed.sum() > 100
    import cv2

    for q in np.unique(b[changed]):  # a part takes cells within 2 px of itself
        near = cv2.dilate((a == q).astype(np.uint8), np.ones((5, 5), np.uint8)) > 0
        assert near[changed & (b == q)].all()


def test_truncation_leaves_nothing_outside_the_box():
    iuv = person()
    box = bbox(iuv[..., 0] > 0)
    extent = box[2:] - box[:2]
    sides = set()
    for seed in range(12):
        out = run(iuv, seed, **dict(PIXELS, truncate_prob=1.0, truncate_max=0.5))
        got = bbox(out[..., 0] > 0)
        moved = np.abs(got - box)
        assert (moved <= 1).sum() == 3  # one side moved in
        side = int(np.argmax(moved))
        assert 0.05 * extent[side % 2] - 1 <= moved[side] <= 0.5 * extent[side % 2] + 1
        assert (got[:2] >= box[:2]).all() and (got[2:] <= box[2:]).all()
        sides.add(side)
        cut = np.zeros(iuv.shape[:2], bool)
        cut[got[1] : got[3], got[0] : got[2]] = True
        assert np.array_equal(out[cut], iuv[cut])  # inside the box: the frame as it was
    assert len(sides) >= 3


def test_second_person_adds_or_hides_pixels_inside_the_box():
    iuv = person()
    fg = iuv[..., 0] > 0
    box = bbox(fg)
    added = removed = 0
    for seed in range(12):
        out = run(iuv, seed, **dict(PIXELS, second_prob=1.0))
        new = out[..., 0] > 0
        added += int((new & ~fg).sum() > 50)
        removed += int((fg & ~new).sum() > 50)
        outside = np.ones_like(fg)
        outside[box[1] : box[3], box[0] : box[2]] = False
        assert not new[outside].any()
    assert added >= 3 and removed >= 2, (added, removed)


def test_holes_remove_pixels_inside_the_person():
    iuv = person()
    fg = iuv[..., 0] > 0
    for seed in range(4):
        out = run(iuv, seed, **dict(PIXELS, hole_prob=1.0, hole_px=6.0, hole_count=2))
        new = out[..., 0] > 0
        assert not (new & ~fg).any() and 30 < (fg & ~new).sum() < 0.2 * fg.sum()


def test_quantisation_leaves_at_most_the_levels_asked_for():
    iuv = person()
    out = run(iuv, **dict(PIXELS, uv_levels=8))
    fg = out[..., 0] > 0
    levels = np.unique(out[fg, 1])
    assert len(np.unique(iuv[fg, 1])) > 100 and len(levels) <= 8
    assert set(levels.tolist()) <= {int(round(k * 255 / 7)) for k in range(8)}


def test_uv_noise_raises_and_part_maps_lower_the_high_frequency_energy():
    iuv = person()
    clean = iuv_stats.measure_set([iuv])["uv_hf_u"]
    noisy = iuv_stats.measure_set([run(iuv, **dict(PIXELS, uv_pixel_noise=3.0))])["uv_hf_u"]
    grid_noise = iuv_stats.measure_set([run(iuv, **dict(OFF, uv_noise=6.0, uv_sigma=1.0))])["uv_hf_u"]
    assert clean < 1.0 and noisy > clean + 5.0 and grid_noise > clean + 3.0, (clean, noisy, grid_noise)


def test_fast_enough_for_every_training_sample():
    for size in (128, 224):
        iuv = person(size)
        run(iuv)
        times = []
        for seed in range(20):
            t = time.perf_counter()
            run(iuv, seed)
            times.append(time.perf_counter() - t)
        assert np.median(times) < 0.05, (size, np.median(times))  # ~3 ms on one core


# ------------------------------------------------------------------ calibration


def _real_crops(size: int) -> list[np.ndarray]:
    people = select_people(read_iuv_people(DENSEPOSE / "demo_im_IUV.png"), min_pixels=2000)
    return [crop_person(q.iuv, size, 165.0 / 224.0 * size)[0] for q in people]


@pytest.mark.gl
def test_statistics_move_toward_densepose_real_estimate(tmp_path):
    """Built 128 px frames (recipes/smoke.yaml), clean and corrupted with the defaults, against
    the people of DensePose's real estimate cropped alike (docs/predict.md has the table)."""
    if not (DENSEPOSE / "demo_im_INDS.png").is_file():
        pytest.skip(f"DensePose's real estimate not found at {DENSEPOSE}")
    from mocagen.errors import RenderError
    from mocagen.render.platforms import get_context
    from mocagen.shards import open_dataset

    try:
        get_context()
    except RenderError as exc:
        pytest.skip(f"no off-screen GL: {exc}")
    out = tmp_path / "smoke128"
    args = [MOCAGEN, "build", str(SMOKE), "--no-progress", "--set", f"output.dir={out}", "--set", "render.resolution=[128,128]",
            "--set", "render.channels=[iuv]", "--workers", "1", "--backend", "serial"]  # fmt: skip
    proc = subprocess.run(args, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    split = open_dataset(out)["train"]
    clean = [split.read(i, ["iuv"])["iuv"] for i in range(len(split))]
    corrupted = [corrupt_iuv(f, np.random.default_rng([0, i])) for i, f in enumerate(clean)]
    table = iuv_stats.compare({"real": iuv_stats.measure_set(_real_crops(128)), "clean": iuv_stats.measure_set(clean),
                               "corrupted": iuv_stats.measure_set(corrupted)})  # fmt: skip
    assert table["real"]["people"] == 4 and table["clean"]["people"] > 200
    for key in ("roughness", "area_l1", "missing_small", "stray_share", "hole_share"):
        assert iuv_stats.closer(table, key), (key, {n: r[key] for n, r in table.items()})
    for key in ("uv_hf_u", "uv_hf_v"):  # the clean frames are already near here: closer or within 0.25
        r, c = table["real"][key], table["corrupted"][key]
        assert iuv_stats.closer(table, key) or abs(c - r) < 0.25, (key, {n: t[key] for n, t in table.items()})
    assert table["corrupted"]["missing_small"] > 3 * table["clean"]["missing_small"]


# ------------------------------------------------------------------ config


@pytest.mark.parametrize(("key", "value", "message"), [
    ("augment.densepose", 1.5, "augment.densepose: expected true, false or a probability in [0, 1], found 1.5"),
    ("augment.densepose", "often", "augment.densepose: expected"),
    ("augment.densepose_params.box_px", 3, "augment.densepose_params.box_px: expected 0 (no resampling) or a grid of at least 8 cells, found 3"),
    ("augment.densepose_params.drop_prob", 2.0, "augment.densepose_params.drop_prob: expected a probability in [0, 1], found 2.0"),
    ("augment.densepose_params.uv_levels", 1, "augment.densepose_params.uv_levels: expected an int in 2..256"),
    ("augment.densepose_params.native_px", [300, 200], "augment.densepose_params.native_px: expected [lo, hi] pixels with 0 < lo <= hi"),
    ("augment.densepose_params.hole_px", -1.0, "augment.densepose_params.hole_px: expected a finite value >= 0, found -1.0"),
    ("augment.densepose_params.boxpx", 112, "unknown key 'augment.densepose_params.boxpx'; did you mean 'augment.densepose_params.box_px'?"),
])  # fmt: skip
def test_config_errors_name_the_key(key, value, message):
    from mocagen.train.config import load_config

    with pytest.raises(RecipeError) as exc:
        load_config(None, {key: value})
    assert message in str(exc.value) and "\n" not in str(exc.value)


def test_config_accepts_bool_probability_and_overrides(tmp_path):
    from mocagen.train.config import load_config
    from mocagen.train.evaluate import config_from_json

    assert load_config(None).augment.densepose_prob == 0.0
    assert load_config(None, {"augment.densepose": True}).augment.densepose_prob == 1.0
    cfg = load_config(None, {"augment.densepose": 0.25, "augment.densepose_params.box_px": 56,
                             "augment.densepose_params.native_px": [100, 200]})  # fmt: skip
    assert cfg.augment.densepose_prob == 0.25 and cfg.augment.densepose_params.box_px == 56
    again = config_from_json(json.dumps(cfg.to_dict()))  # a checkpoint's config.json
    assert again.augment == cfg.augment and again.augment.densepose_params.native_px == (100.0, 200.0)


@pytest.mark.parametrize("name", ["train-cpu", "train-cpu-real"])
def test_shipped_densepose_config_is_the_cpu_proof_with_the_corruption_and_predicts_crop_on(name):
    from mocagen.train.config import load_config

    root = Path(__file__).resolve().parents[2] / "recipes"
    base, dp = load_config(root / f"{name}.yaml").to_dict(), load_config(root / f"{name}-densepose.yaml").to_dict()
    assert dp["augment"]["densepose"] not in (False, 0.0) and base["augment"]["densepose"] is False
    assert dp["augment"]["recrop"] == 0.5 and base["augment"]["recrop"] == 0.0
    assert dp["output"]["dir"] != base["output"]["dir"]
    for d in (base, dp):
        d["augment"].pop("densepose"), d["augment"].pop("recrop"), d["output"].pop("dir")
    # the real-motion proof's second-order part statistics read DensePose's noise: its DensePose
    # recipe keeps the affine fit, which reads real estimates better (docs/results.md)
    assert dp["model"].pop("stats_fit") == "affine" and base["model"].pop("stats_fit") in ("affine", "quadratic")
    assert dp == base


def test_user_error_on_the_command_line_is_one_line(tmp_path, capsys):
    from mocagen.cli import main

    with pytest.raises(SystemExit) as exc:
        main(["train", str(Path(__file__).resolve().parents[2] / "recipes" / "train-cpu.yaml"), "--set", "augment.densepose=2"])
    assert exc.value.code != 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "augment.densepose: expected true, false or a probability in [0, 1], found 2" in err[0]


# ------------------------------------------------------------------ data pipeline


def test_dataset_corrupts_the_input_and_keeps_the_targets(fake_dataset, synth_template):
    from mocagen.shards.reader import open_dataset
    from mocagen.train.data import AugmentConfig, ShardDataset

    split = open_dataset(fake_dataset)["train"]
    base = dict(flip_prob=0.0, scale=0.0, translate=0.0, occlusion_prob=0.0)
    plain = ShardDataset(split, synth_template, 64, 32, 16, AugmentConfig(**base), seed=1)
    dp = ShardDataset(split, synth_template, 64, 32, 16, AugmentConfig(**base, densepose=True), seed=1)
    never = ShardDataset(split, synth_template, 64, 32, 16, AugmentConfig(**base, densepose=0.0), seed=1)
    for i in (0, 5, 17):
        a, b, c = plain[i], dp[i], never[i]
        assert not np.array_equal(a["image"].numpy(), b["image"].numpy())
        assert np.array_equal(a["image"].numpy(), c["image"].numpy())
        for k in ("gt_parts", "joints2d", "joints3d", "pose", "beta", "cam", "corr_xy"):
            assert np.array_equal(a[k].numpy(), b[k].numpy()), k
        assert np.array_equal(b["image"].numpy(), dp[i]["image"].numpy())  # the same draw again
    dp.epoch = 1
    assert not np.array_equal(dp[0]["image"].numpy(), ShardDataset(split, synth_template, 64, 32, 16,
                              AugmentConfig(**base, densepose=True), seed=1)[0]["image"].numpy())  # fmt: skip
    half = ShardDataset(split, synth_template, 64, 32, 16, AugmentConfig(**base, densepose=0.5), seed=1)
    hit = sum(not np.array_equal(half[i]["image"].numpy(), plain[i]["image"].numpy()) for i in range(len(split)))
    assert 0.3 * len(split) < hit < 0.7 * len(split)


def test_fixed_corruption_does_not_depend_on_seed_or_epoch(fake_dataset, synth_template):
    from mocagen.shards.reader import open_dataset
    from mocagen.train.data import ShardDataset

    split = open_dataset(fake_dataset)["test"]
    p = CorruptionParams()
    a = ShardDataset(split, synth_template, 64, 32, 16, None, seed=0, corrupt=p, corrupt_seed=5)
    b = ShardDataset(split, synth_template, 64, 32, 16, None, seed=9, corrupt=p, corrupt_seed=5)
    b.epoch = 3
    c = ShardDataset(split, synth_template, 64, 32, 16, None, seed=0, corrupt=p, corrupt_seed=6)
    want = corrupt_iuv(split.read(3, ["iuv"])["iuv"], np.random.default_rng([5, 3]), p)
    assert np.array_equal(a.augmented(3)["iuv"], want)
    assert np.array_equal(a[3]["image"].numpy(), b[3]["image"].numpy())
    assert not np.array_equal(a[3]["image"].numpy(), c[3]["image"].numpy())


# ------------------------------------------------------------------ evaluate --corrupt


@pytest.fixture(scope="module")
def tiny_ckpt(fake_dataset, template_file, tmp_path_factory):
    return train_tiny(fake_dataset, template_file, tmp_path_factory.mktemp("dp_run"), {
        "data.batch_size": 4, "data.correspondences": 32, "model.hidden": 64, "render.samples": 512, "optim.steps": 3,
        "optim.lr_generator": 1e-3, "output.checkpoint_every": 3, "output.log_every": 1,
    })  # fmt: skip


def test_evaluate_on_corrupted_frames_differs_and_repeats(tiny_ckpt, fake_dataset):
    from mocagen.train.evaluate import evaluate

    clean = evaluate(tiny_ckpt, str(fake_dataset), "test")
    bad = evaluate(tiny_ckpt, str(fake_dataset), "test", corrupt="densepose", corrupt_seed=0)
    again = evaluate(tiny_ckpt, str(fake_dataset), "test", corrupt="densepose", corrupt_seed=0)
    other = evaluate(tiny_ckpt, str(fake_dataset), "test", corrupt="densepose", corrupt_seed=1)
    assert "corrupt" not in clean and bad["corrupt"]["model"] == "densepose" and bad["corrupt"]["seed"] == 0
    assert bad["corrupt"]["params"]["box_px"] == 112
    assert abs(bad["mpjpe_mm"] - clean["mpjpe_mm"]) > 1e-3
    assert bad["mpjpe_mm"] == again["mpjpe_mm"] and other["mpjpe_mm"] != bad["mpjpe_mm"]
    # the segmentation scores compare against the clean labels: same truth, another input
    assert bad["frames"] == clean["frames"] == 16


def test_evaluate_cli_names_the_corruption(tiny_ckpt, fake_dataset):
    from mocagen.cli.evaluate import evaluate as cmd

    res = CliRunner().invoke(cmd, [str(tiny_ckpt), str(fake_dataset), "--corrupt", "densepose", "--corrupt-seed", "2"])
    assert res.exit_code == 0, res.output
    assert "corrupted by the densepose model, seed 2" in res.output and "(densepose-corrupted)" in res.output
    m = json.loads((tiny_ckpt.parent / "metrics-test-densepose.json").read_text())
    assert m["corrupt"]["seed"] == 2 and m["frames"] == 16
    res = CliRunner().invoke(cmd, ["--baseline", "mean", str(fake_dataset), "--corrupt", "densepose"])
    assert res.exit_code != 0 and "--corrupt applies to one checkpoint" in res.output


def test_corruption_stats_cli(fake_dataset, tmp_path):
    if not (DENSEPOSE / "demo_im_INDS.png").is_file():
        pytest.skip(f"DensePose's real estimate not found at {DENSEPOSE}")
    from mocagen.cli.evaluate import evaluate as cmd

    out = tmp_path / "stats.json"
    args = [str(fake_dataset), "--corruption-stats", "--real", str(DENSEPOSE / "demo_im_IUV.png"), "--max-frames", "8",
            "--json", str(out), "--set", "augment.densepose_params.drop_prob=1.0"]  # fmt: skip
    res = CliRunner().invoke(cmd, args)
    assert res.exit_code == 0, res.output
    assert "| small parts missing (hands, feet, head halves) |" in res.output and "closer to real" in res.output
    doc = json.loads(out.read_text())
    assert doc["people"] == 4 and doc["size"] == 64 and len(doc["frames"]) == 8 and doc["params"]["drop_prob"] == 1.0
    assert doc["table"]["corrupted"]["missing_small"] > 0.8  # 4 of 6 hands and feet, 1 of 2 head halves
    res = CliRunner().invoke(cmd, [str(fake_dataset), "--corruption-stats", "--real", str(DENSEPOSE / "demo_im_IUV.png"),
                                   "--set", "optim.steps=3"])  # fmt: skip
    assert res.exit_code != 0 and "--set takes augment.densepose_params.KEY=VALUE" in res.output
