"""Upper-body layers of the generated motion sets: a per-clip resting style and gestures
(wave, point, reach, throw, clap, cheer, hands on hips, punches, phone, arm circles,
shrug, look around, crossed arms, stretch), blended over time windows.

Angles are left-convention degrees (x, y, z) as in ``mocagen.motion.synth.pose``; a
gesture written for "Left" drives the right side through the same numbers.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from mocagen.motion.synth.curves import bump, ease, keys
from mocagen.motion.synth.pose import JointAngles, add, blend
from mocagen.motion.synth.skeleton import FPS, SIDES, UPPER


def resting_style(rng: np.random.Generator, n: int) -> JointAngles:
    """The clip's standing posture: lean, head carriage, arms hanging near the body."""
    u = rng.uniform
    pose = {j: np.zeros((n, 3)) for j in UPPER}
    pose["Spine"][:] = [u(-3, 8), 0, u(-3, 3)]
    pose["Spine1"][:] = [u(-3, 5), 0, 0]
    pose["Neck"][:] = [u(-5, 10), 0, 0]
    pose["Head"][:] = [u(-10, 10), u(-10, 10), u(-5, 5)]
    for side in SIDES:
        pose[f"{side}Shoulder"][:] = [0, 0, u(-5, 8)]
        pose[f"{side}Arm"][:] = [u(-12, 5), u(-15, 15), u(-24, -8)]
        pose[f"{side}ForeArm"][:] = [u(-30, -5), u(-20, 20), 0]
        pose[f"{side}Hand"][:] = [u(-15, 15), 0, u(-10, 10)]
    return pose


# (rng, times (T,) s, side) -> [(joint, (T, 3) or (3,) degrees, "set" (blend towards) | "add")]
Gesture = Callable[[np.random.Generator, np.ndarray, str], list[tuple[str, np.ndarray, str]]]


def _wave(rng: np.random.Generator, t: np.ndarray, s: str) -> list:  # type: ignore[type-arg]
    f, u = rng.uniform(1.5, 3.0), rng.uniform
    osc = np.sin(2 * np.pi * f * t)
    arm = np.stack([np.full_like(t, u(-45, -5)), u(-10, 20) + u(15, 25) * osc, np.full_like(t, u(55, 85))], -1)
    return [(f"{s}Arm", arm, "set"), (f"{s}ForeArm", np.array([u(-125, -75), u(-10, 30), 0]), "set"),
            (f"{s}Hand", np.stack([0 * t, 0 * t, 20 * np.sin(2 * np.pi * f * t + 1)], -1), "set"),
            ("Head", np.array([u(-10, 5), u(5, 20) * (1 if s == "Left" else -1), 0]), "add")]  # fmt: skip


def _point(rng: np.random.Generator, t: np.ndarray, s: str) -> list:  # type: ignore[type-arg]
    u = rng.uniform
    z = u(-15, 55)
    return [(f"{s}Arm", np.array([u(-110, -50), u(-20, 20), z]), "set"),
            (f"{s}ForeArm", np.array([u(-25, 0), u(-40, 10), 0]), "set"), (f"{s}Hand", np.array([u(-15, 10), 0, 0]), "set"),
            ("Neck", np.array([0, 0.3 * z * (1 if s == "Left" else -1), 0]), "add"),
            ("Head", np.array([u(-10, 10), 0.4 * z * (1 if s == "Left" else -1), 0]), "add")]  # fmt: skip


def _reach(rng: np.random.Generator, t: np.ndarray, s: str) -> list:  # type: ignore[type-arg]
    u = rng.uniform
    x = u(-170, -20)
    out = [(f"{s}Arm", np.array([x, u(-30, 30), u(-20, 80)]), "set"),
           (f"{s}ForeArm", np.array([u(-60, -5), u(-40, 40), 0]), "set"), (f"{s}Hand", np.array([u(-40, 30), 0, u(-20, 20)]), "set")]  # fmt: skip
    low = np.clip((-x - 20) / 40, 0, 1) * np.clip((80 + x) / 30, 0, 1)  # reaching forward-down bends the trunk
    bend = u(10, 25) * (1 - low) if x > -60 else 0.0
    out += [(j, np.array([bend, u(-10, 10), u(-8, 8)]), "add") for j in ("Spine", "Spine1")]
    return out


def _throw(rng: np.random.Generator, t: np.ndarray, s: str) -> list:  # type: ignore[type-arg]
    u = rng.uniform
    sp = t / max(t[-1], 1e-6)
    at = [0.0, 0.35, 0.55, 0.75, 1.0]
    arm = keys(sp, at, [np.array(a) for a in ([u(20, 45), u(-70, -40), u(60, 80)],) * 2 +
                        ([u(-110, -80), u(-10, 10), u(40, 70)], [u(-60, -40), u(10, 30), u(10, 30)]) * 1 +
                        ([u(-60, -40), u(10, 30), u(10, 30)],)])  # fmt: skip
    fore = keys(sp, at, [np.array([v, 0, 0]) for v in (u(-110, -80), u(-110, -80), u(-30, -5), -40.0, -40.0)])
    tw = u(8, 18) * (1 if s == "Left" else -1)
    twist = keys(sp, at, [np.array([0, v, 0]) for v in (tw, tw, -tw, -tw, -tw)])
    return [(f"{s}Arm", arm, "set"), (f"{s}ForeArm", fore, "set")] + [(j, twist, "add") for j in ("Spine", "Spine1", "Spine2")]


def _both(items: list) -> list:  # type: ignore[type-arg]
    """A Left-side list -> both sides (the same numbers drive the mirrored right side)."""
    return items + [(j.replace("Left", "Right", 1), v, op) for j, v, op in items if j.startswith("Left")]


def _clap(rng: np.random.Generator, t: np.ndarray, s: str) -> list:  # type: ignore[type-arg]
    u, f = rng.uniform, rng.uniform(1.8, 3.0)
    fore = np.stack([u(-100, -80) + 15 * np.sin(2 * np.pi * f * t), 0 * t, 0 * t], -1)
    return _both([("LeftArm", np.array([u(-70, -45), u(-50, -30), u(0, 15)]), "set"), ("LeftForeArm", fore, "set")])


def _cheer(rng: np.random.Generator, t: np.ndarray, s: str) -> list:  # type: ignore[type-arg]
    u, f = rng.uniform, rng.uniform(1.0, 2.5)
    arm = np.stack([u(-170, -140) + 12 * np.sin(2 * np.pi * f * t), 0 * t, np.full_like(t, u(5, 35))], -1)
    return _both([("LeftArm", arm, "set"), ("LeftForeArm", np.array([u(-40, 0), 0, 0]), "set")])


def _hips(rng: np.random.Generator, t: np.ndarray, s: str) -> list:  # type: ignore[type-arg]
    u = rng.uniform
    one = [(f"{s}Arm", np.array([u(0, 20), u(-60, -30), u(25, 45)]), "set"),
           (f"{s}ForeArm", np.array([u(-115, -85), 0, 0]), "set"), (f"{s}Hand", np.array([u(-30, -10), 0, 0]), "set")]  # fmt: skip
    return _both([(j.replace("Right", "Left", 1), v, op) for j, v, op in one]) if rng.random() < 0.6 else one


def _punch(rng: np.random.Generator, t: np.ndarray, s: str) -> list:  # type: ignore[type-arg]
    u, f = rng.uniform, rng.uniform(1.2, 2.2)
    out = []
    for k, side in enumerate(SIDES):
        hit = np.clip(np.sin(np.pi * f * t + k * np.pi / 2), 0, None) ** 2 * (np.sin(np.pi * f * t / 2 + k * np.pi / 2) > 0)
        out += [(f"{side}Arm", np.stack([-40 - 50 * hit, -30 + 20 * hit, 10 + 15 * hit], -1), "set"),
                (f"{side}ForeArm", np.stack([-125 + 120 * hit, 0 * t, 0 * t], -1), "set")]  # fmt: skip
    return out + [("Spine", np.array([u(5, 15), 0, 0]), "add")]


def _phone(rng: np.random.Generator, t: np.ndarray, s: str) -> list:  # type: ignore[type-arg]
    u = rng.uniform
    return [(f"{s}Arm", np.array([u(-40, -15), u(-50, -20), u(5, 30)]), "set"),
            (f"{s}ForeArm", np.array([u(-145, -125), u(-30, 30), 0]), "set"), (f"{s}Hand", np.array([u(-30, 0), 0, 0]), "set")]  # fmt: skip


def _circles(rng: np.random.Generator, t: np.ndarray, s: str) -> list:  # type: ignore[type-arg]
    w = 2 * np.pi * rng.uniform(0.7, 1.2)
    arm = np.stack([-80 + 50 * np.sin(w * t), 0 * t, 45 + 30 * np.cos(w * t)], -1)
    return _both([("LeftArm", arm, "set"), ("LeftForeArm", np.array([-10.0, 0, 0]), "set")])


def _shrug(rng: np.random.Generator, t: np.ndarray, s: str) -> list:  # type: ignore[type-arg]
    u = rng.uniform
    return _both([("LeftShoulder", np.array([0, 0, u(12, 25)]), "add"), ("LeftArm", np.array([0, 0, u(5, 15)]), "add"),
                  ("LeftForeArm", np.array([u(-40, -15), u(10, 40), 0]), "add")])  # fmt: skip


def _look(rng: np.random.Generator, t: np.ndarray, s: str) -> list:  # type: ignore[type-arg]
    u = rng.uniform
    sp = t / max(t[-1], 1e-6)
    yaw = keys(sp, [0, 0.4, 0.7, 1.0], [np.array([u(-15, 20), v, u(-10, 10)]) for v in (u(-70, 70), u(-70, 70), u(-70, 70), 0)])
    return [("Neck", 0.45 * yaw, "add"), ("Head", 0.55 * yaw, "add")]


def _cross(rng: np.random.Generator, t: np.ndarray, s: str) -> list:  # type: ignore[type-arg]
    u = rng.uniform
    return _both([("LeftArm", np.array([u(-35, -20), u(-60, -40), u(-30, -20)]), "set"),
                  ("LeftForeArm", np.array([u(-115, -100), u(-20, 10), 0]), "set")])  # fmt: skip


def _stretch(rng: np.random.Generator, t: np.ndarray, s: str) -> list:  # type: ignore[type-arg]
    u = rng.uniform
    lean = u(6, 14) * (1 if s == "Left" else -1)
    return _both([("LeftArm", np.array([u(-170, -150), 0, u(10, 30)]), "set"), ("LeftForeArm", np.array([u(-20, 0), 0, 0]), "set")]) + [
        (j, np.array([0, 0, -lean]), "add") for j in ("Spine", "Spine1", "Spine2")]  # fmt: skip


class GestureSpec(NamedTuple):
    """A gesture: what it does to the joints, how often it is drawn, how long it lasts."""

    layers: Gesture
    probability: float
    duration_s: tuple[float, float]


GESTURES: dict[str, GestureSpec] = {
    "wave": GestureSpec(_wave, 0.14, (1.0, 3.0)), "point": GestureSpec(_point, 0.12, (0.8, 2.5)),
    "reach": GestureSpec(_reach, 0.14, (0.8, 2.5)), "throw": GestureSpec(_throw, 0.08, (0.9, 1.4)),
    "clap": GestureSpec(_clap, 0.06, (1.0, 2.5)), "cheer": GestureSpec(_cheer, 0.07, (1.0, 2.5)),
    "hips": GestureSpec(_hips, 0.07, (1.2, 3.0)), "punch": GestureSpec(_punch, 0.07, (1.2, 3.0)),
    "phone": GestureSpec(_phone, 0.05, (1.5, 3.5)), "circles": GestureSpec(_circles, 0.05, (1.5, 3.0)),
    "shrug": GestureSpec(_shrug, 0.05, (0.7, 1.2)), "look": GestureSpec(_look, 0.06, (1.5, 3.5)),
    "cross": GestureSpec(_cross, 0.04, (1.5, 3.5)),
}  # fmt: skip
# "stretch" is drawn apart from the others (6% of the draws), with this spec
STRETCH = GestureSpec(_stretch, 0.0, (1.5, 3.0))
_DRAWN = list(GESTURES)
_DRAW_P = np.array([GESTURES[g].probability for g in _DRAWN])


def add_gestures(rng: np.random.Generator, pose: JointAngles, start: int, n: int) -> list[str]:
    """Overlay 0-2 random gestures on frames [start, n) of ``pose``; returns their names."""
    count = int(rng.choice(3, p=[0.2, 0.5, 0.3]))
    names = []
    for _ in range(count):
        name = _DRAWN[int(rng.choice(len(_DRAWN), p=_DRAW_P / _DRAW_P.sum()))] if rng.random() > 0.06 else "stretch"
        fn, _, (lo, hi) = GESTURES.get(name, STRETCH)
        avail = (n - start) / FPS
        dur = min(rng.uniform(lo, hi), avail)
        g0 = start + int(rng.uniform(0, max(avail - dur, 0)) * FPS)
        g1 = min(n, g0 + max(int(dur * FPS), 2))
        t = np.arange(g1 - g0) / FPS
        ramp = min(0.35, t[-1] / 3)
        w = bump(t, 0, ramp, t[-1] - ramp, t[-1]) if g1 < n else ease(t, 0, ramp)  # held to the end
        side = SIDES[int(rng.integers(2))]
        for joint, value, op in fn(rng, t, side):
            (blend if op == "set" else add)(pose, joint, value, w, slice(g0, g1))
        names.append(name)
    return names
