"""Generated motion sets (``mocagen motions synth --n N --seed S``): deterministic per
(seed, index), joint angles inside LIMITS, planted feet, grounded after retargeting,
~107 frames a clip, diverse poses, and usable as a recipe source."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from mocagen.cli import cli
from mocagen.motion import load_motion
from mocagen.motion.kinematics import forward_kinematics
from mocagen.motion.synth import KINDS, clip_name, generate_clip, write_generated
from mocagen.motion.synth.pose import joint_angles, limits
from mocagen.motion.synth.skeleton import NAMES, REST

SAMPLE = 50  # clips of seed 0 the plausibility checks read back from BVH
_FEET = [NAMES.index(n) for n in ("LeftFoot", "LeftToeBase", "RightFoot", "RightToeBase")]
GROUND_M = 0.005  # a foot point this close to the ground in two frames counts as planted
SLIDE_BOUND_CM = 1.0  # ... and may move at most this far horizontally per frame (30 fps)


@pytest.fixture(scope="module")
def sample(tmp_path_factory: pytest.TempPathFactory) -> list:  # type: ignore[type-arg]
    """(path, SourceClip, world joint positions (T, 25, 3)) of clips 0..49 of seed 0, read back."""
    out = []
    for path in write_generated(tmp_path_factory.mktemp("gen"), SAMPLE, seed=0):
        clip = load_motion(path)
        assert clip.joint_names == NAMES and clip.unit_scale == pytest.approx(0.01), path
        _, pos = forward_kinematics(clip.parents, clip.rotations, clip.root_translation, clip.offsets)
        out.append((path, clip, pos))
    return out


def test_same_seed_and_index_give_the_same_bytes_whatever_n(tmp_path: Path) -> None:
    a = write_generated(tmp_path / "a", 6, seed=11)
    b = write_generated(tmp_path / "b", 2, seed=11, start=4)
    c = write_generated(tmp_path / "c", 1, seed=11, start=5)
    assert [p.name for p in a] == [clip_name(11, i) for i in range(6)] == [f"synth-11-{i:05d}.bvh" for i in range(6)]
    assert a[4].read_bytes() == b[0].read_bytes() and a[5].read_bytes() == b[1].read_bytes() == c[0].read_bytes()
    assert len({p.read_bytes() for p in a}) == 6  # clips differ
    other = write_generated(tmp_path / "d", 1, seed=12, start=5)
    assert other[0].read_bytes() != c[0].read_bytes()
    rot1, root1, info1 = generate_clip(11, 5)
    rot2, root2, info2 = generate_clip(11, 5)
    assert np.array_equal(rot1, rot2) and np.array_equal(root1, root2) and info1 == info2


def test_processes_write_the_same_bytes(tmp_path: Path) -> None:
    serial = write_generated(tmp_path / "one", 64, seed=3, start=100)
    parallel = write_generated(tmp_path / "two", 64, seed=3, start=100, workers=2)
    assert [p.read_bytes() for p in serial] == [p.read_bytes() for p in parallel]


def test_every_joint_angle_read_back_is_inside_its_limits(sample) -> None:  # type: ignore[no-untyped-def]
    worst = {}
    for path, clip, _ in sample:
        for j, name in enumerate(NAMES):
            ang = joint_angles(name, clip.rotations[:, j])
            for axis, (lo, hi) in enumerate(limits(name)):
                if name == "Hips" and axis == 1:
                    continue  # heading is free
                assert ang[:, axis].min() >= lo - 0.05 and ang[:, axis].max() <= hi + 0.05, (path.name, name, axis, lo, hi)
            worst[name] = np.maximum(worst.get(name, 0), np.abs(ang).max(0))
    # the limits are used, not just respected: knees bend past 120, hips flex past 90, elbows past 120
    assert worst["LeftLeg"][0] > 120 and worst["RightUpLeg"][0] > 90 and worst["LeftForeArm"][0] > 120


def _angle_deg(pos: np.ndarray, a: int, b: int, c: int) -> np.ndarray:
    u, v = pos[:, b] - pos[:, a], pos[:, c] - pos[:, b]
    cos = np.sum(u * v, -1) / (np.linalg.norm(u, axis=-1) * np.linalg.norm(v, axis=-1))
    return np.degrees(np.arccos(np.clip(cos, -1, 1)))


def test_feet_are_planted_and_never_below_the_ground(sample) -> None:  # type: ignore[no-untyped-def]
    slides, planted = [], 0
    for path, _, pos in sample:
        h = pos[:, _FEET, 1] - REST[_FEET, 1]  # foot point height above its standing height
        assert h.min() > -0.01, (path.name, h.min())
        on = (h[1:] < GROUND_M) & (h[:-1] < GROUND_M)
        step_cm = 100 * np.linalg.norm(pos[1:, _FEET][..., [0, 2]] - pos[:-1, _FEET][..., [0, 2]], axis=-1)
        assert on.any(), path.name  # every clip stands somewhere
        assert step_cm[on].max() <= SLIDE_BOUND_CM, (path.name, step_cm[on].max())
        slides.append(np.percentile(step_cm[on], 95))
        planted += int(on.sum())
        head = pos[:, NAMES.index("Head"), 1]
        assert (head - pos[:, 0, 1]).min() > 0.05 and head.min() > 0.6, path.name  # bends, never flips over
    assert planted > 50 * SAMPLE and np.median(slides) < 0.3


def test_lengths_spread_around_107_frames() -> None:
    frames = np.array([generate_clip(2019, i)[2]["frames"] for i in range(200)])  # the rehearsal set
    assert 100 <= frames.mean() <= 115 and frames.min() >= 60 and frames.max() <= 200
    assert frames.std() > 20 and (frames > 150).sum() >= 5 and (frames < 80).sum() >= 20


def test_poses_and_activities_are_diverse(sample) -> None:  # type: ignore[no-untyped-def]
    kinds = {k for i in range(SAMPLE) for k in generate_clip(0, i)[2]["activities"]}
    assert len(kinds) >= 8 and kinds <= set(KINDS)
    gestures = {g for i in range(SAMPLE) for g in generate_clip(0, i)[2]["gestures"]}
    assert len(gestures) >= 8
    knee, elbow, arm_up = [], [], []
    for _, _, pos in sample:
        for s in ("Left", "Right"):
            i = [NAMES.index(f"{s}{n}") for n in ("UpLeg", "Leg", "Foot", "Arm", "ForeArm", "Hand")]
            knee.append(_angle_deg(pos, i[0], i[1], i[2]))
            elbow.append(_angle_deg(pos, i[3], i[4], i[5]))
            d = pos[:, i[4]] - pos[:, i[3]]
            arm_up.append(np.degrees(np.arccos(np.clip(-d[:, 1] / np.linalg.norm(d, axis=-1), -1, 1))))
    knee, elbow, arm_up = (np.concatenate(x) for x in (knee, elbow, arm_up))
    assert np.percentile(knee, 1) < 12 and knee.max() > 120 and knee.max() < 152  # standing knees stay soft
    assert np.percentile(elbow, 1) < 10 and elbow.max() > 120 and elbow.max() < 152
    assert arm_up.max() > 150  # from hanging to overhead
    # pairwise: every clip's (mean, std) of its 75 joint angles differs from every other one
    feats = []
    for _, clip, _ in sample:
        ang = np.concatenate([joint_angles(n, clip.rotations[:, j]) for j, n in enumerate(NAMES) if n != "Hips"], 1)
        feats.append(np.concatenate([ang.mean(0), ang.std(0)]))
    f = np.array(feats)
    dist = np.linalg.norm(f[:, None] - f[None], axis=-1)[np.triu_indices(len(f), 1)]
    assert dist.min() > 20 and np.median(dist) > 80


def test_retargeted_mean_body_stays_on_the_ground(sample, body) -> None:  # type: ignore[no-untyped-def]
    from mocagen.body.lbs import ShapedBody
    from mocagen.retarget.check import check_transfer
    from mocagen.retarget.transfer import transfer

    if body.meta.get("stand_in"):
        pytest.skip("needs the real body template (mesh vertices)")
    shaped = ShapedBody(body)
    lowest = []
    for path, clip, _ in sample[:16]:
        tr = transfer(clip, body)
        row = check_transfer(tr)
        assert row.ok and row.nan_count == 0, (path.name, row)
        verts = shaped.pose(tr.clip.theta, tr.clip.root_translation).vertices
        lowest.append(float(verts[..., 1].min()))
    assert min(lowest) >= -0.01, lowest  # lowest vertex (the sole) at most 1 cm under y = 0
    assert np.median(lowest) < 0.02  # and the body does stand on the ground


def test_recipe_source_builds_the_set_once_into_the_cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from mocagen.errors import RecipeError
    from mocagen.pipeline.inputs import resolve_motions
    from mocagen.recipe import recipe_from_dict

    monkeypatch.setenv("MOCAGEN_CACHE", str(tmp_path / "cache"))
    raw = {"sources": {"motions": "builtin:synth:5:7", "identities": {"random": 4}}, "sampling": {"shapes_per_sequence": 2}}
    motions = resolve_motions(recipe_from_dict(raw), tmp_path / "out")
    assert [m.id for m in motions] == [f"builtin:synth:7/synth-7-{i:05d}.bvh" for i in range(5)]
    folder = tmp_path / "cache" / "synth" / "v1-seed7"
    assert all(Path(m.path).parent == folder for m in motions)
    mtimes = [Path(m.path).stat().st_mtime_ns for m in motions]
    again = resolve_motions(recipe_from_dict({**raw, "sources": {**raw["sources"], "motions": "builtin:synth:3:7"}}), tmp_path / "o2")
    assert [m.id for m in again] == [m.id for m in motions[:3]]
    assert [Path(m.path).stat().st_mtime_ns for m in motions] == mtimes  # reused, not rewritten
    assert Path(motions[2].path).read_bytes() == write_generated(tmp_path / "x", 1, seed=7, start=2)[0].read_bytes()
    for bad in ("builtin:synth:0:7", "builtin:synth:x", "builtin:synth:3:7:1", "builtin:synth:2:-1",
                "builtin:synth:100001", f"builtin:synth:2:{2**63}"):  # fmt: skip
        with pytest.raises(RecipeError) as info:
            resolve_motions(recipe_from_dict({**raw, "sources": {**raw["sources"], "motions": bad}}), tmp_path / "o3")
        assert str(info.value).endswith("expected 'builtin:synth:N' or 'builtin:synth:N:SEED' with N in 1..100000 "
                                        f"and SEED >= 0, found {bad!r}"), str(info.value)
    assert not (tmp_path / "cache" / "synth" / "v1-seed-1").exists()


def test_rehearsal_recipe_is_full_pointed_at_2446_generated_clips() -> None:
    from mocagen.recipe import load_recipe
    from mocagen.recipe.load import recipe_to_dict

    root = Path(__file__).resolve().parents[2] / "recipes"
    full, rehearsal = (recipe_to_dict(load_recipe(root / f"{n}.yaml")) for n in ("full", "rehearsal"))
    assert rehearsal["sources"]["motions"] == ["builtin:synth:2446:2019"]
    for key in ("sampling", "split", "render", "parallel", "seed"):
        assert rehearsal[key] == full[key], key
    assert rehearsal["sources"]["identities"] == full["sources"]["identities"] == {**full["sources"]["identities"], "sample": 2781}
    assert {k: v for k, v in rehearsal["output"].items() if k != "dir"} == {k: v for k, v in full["output"].items() if k != "dir"}


def test_cli_writes_a_set_and_rejects_bad_counts(tmp_path: Path) -> None:
    result = CliRunner().invoke(cli, ["motions", "synth", "--n", "3", "--seed", "4", "--start", "10", "--out", str(tmp_path / "s")])
    assert result.exit_code == 0, result.output
    assert "3 clips of set 4" in result.output
    names = sorted(p.name for p in (tmp_path / "s").glob("*.bvh"))
    assert names == ["synth-4-00010.bvh", "synth-4-00011.bvh", "synth-4-00012.bvh"]
    assert (tmp_path / "s" / names[1]).read_bytes() == write_generated(tmp_path / "w", 1, seed=4, start=11)[0].read_bytes()
    bad = CliRunner().invoke(cli, ["motions", "synth", "--n", "0", "--out", str(tmp_path / "t")])
    assert bad.exit_code == 2 and "'--n': 0 is not in the range x>=1" in bad.output
    assert not (tmp_path / "t").exists()


def test_knee_and_pelvis_show_the_activity(sample) -> None:  # type: ignore[no-untyped-def]
    """Squats and sits lower the pelvis, jumps leave the ground, walks travel."""
    seen = set()
    for i, (_, _, pos) in enumerate(sample):
        acts = generate_clip(0, i)[2]["activities"]
        pelvis = pos[:, 0]
        travel = np.linalg.norm(pelvis[-1, [0, 2]] - pelvis[0, [0, 2]])
        if acts == ["sit"] or acts == ["squat"]:
            assert pelvis[:, 1].min() < 0.75, (i, acts)
            seen.add(acts[0])
        if acts == ["jump"]:
            assert (pos[:, _FEET, 1] - REST[_FEET, 1]).min(1).max() > 0.05, (i, acts)
            seen.add("jump")
        if acts in (["walk"], ["run"]):
            assert travel > 0.8, (i, acts, travel)
            seen.add(acts[0])
    assert len(seen) >= 3, seen
