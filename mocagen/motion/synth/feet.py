"""Legs of the generated motion: every planted foot stays where it landed and a two-bone
IK poses the legs to reach it.

``pose_legs`` takes a clip's plan (``mocagen.motion.synth.activities.ClipPlan``): for each
foot the ankle track of its stance phases (flat where it landed, or rolled onto its ball
when the hip is out of reach, the ball fixed) and of its swings (steps, jumps, keyed
kicks). It lowers the pelvis just enough for the legs to reach, then ``solve_leg`` gives
the hip, knee, ankle and toe rotations, every angle clipped into ``pose.LIMITS``.
"""

from __future__ import annotations

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from mocagen.motion.synth.activities import ClipPlan, Swing
from mocagen.motion.synth.curves import ease, keys
from mocagen.motion.synth.pose import (
    LIMITS,
    clip_angles,
    heading_forward,
    heading_left,
    joint_angles,
    joint_matrices,
    rx,
    ry,
)
from mocagen.motion.synth.skeleton import ANKLE_Y_M, JOINT_INDEX, OFFSETS, SIDES

KNEE_MIN_DEG = 4.0  # knees never lock straight: the longest reach is at 4 deg
KNEE_GRID_DEG = np.linspace(KNEE_MIN_DEG, 150.0, 1461)  # knee flexions the leg length is tabulated at


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)


def _basis(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(T, 3, 3) orthonormal columns [a, b orthogonalized, a x b]."""
    a = _unit(a)
    b = _unit(b - np.sum(a * b, -1, keepdims=True) * a)
    return np.stack([a, b, np.cross(a, b)], -1)


def reach_m(side: str) -> float:
    """Longest hip-to-ankle distance of the ``side`` leg (knee at KNEE_MIN_DEG)."""
    thigh, shank = OFFSETS[JOINT_INDEX[f"{side}Leg"]], OFFSETS[JOINT_INDEX[f"{side}Foot"]]
    return float(np.linalg.norm(thigh + rx(np.array(KNEE_MIN_DEG))[0] @ shank))


REACH_M = reach_m("Left")  # longest hip-to-ankle distance (both legs are the same length)
STAND_Y_M = ANKLE_Y_M + 0.024 + 0.993 * REACH_M  # pelvis height when standing, knees soft
HEEL_RISE_DEG = np.linspace(0.0, 45.0, 46)  # heel rises (rolling onto the ball) the pelvis height cap tries

LEG_LENGTHS_M = {side: np.linalg.norm(OFFSETS[JOINT_INDEX[f"{side}Leg"]] + np.einsum("kab,b->ka", rx(KNEE_GRID_DEG), OFFSETS[JOINT_INDEX[f"{side}Foot"]]), axis=-1)
            for side in ("Left", "Right")}  # fmt: skip


def solve_leg(side: str, R0: np.ndarray, p0: np.ndarray, ankle: np.ndarray, foot_yaw: np.ndarray,
              foot_pitch: np.ndarray, toe: np.ndarray) -> dict[str, np.ndarray]:  # fmt: skip
    """Two-bone IK of one leg: local hip, knee, ankle and toe rotations (T, 3, 3) that put
    the ankle at ``ankle`` (T, 3) with the foot turned ``foot_yaw`` and pitched
    ``foot_pitch`` (T,) degrees (+ = toes down) and the toes bent ``toe`` (T,) degrees;
    the knee points along the foot (up when the leg points forward). Hip and ankle are
    clipped into LIMITS (the foot then lands slightly off its target)."""
    hip_off, thigh, shank = (OFFSETS[JOINT_INDEX[f"{side}{n}"]] for n in ("UpLeg", "Leg", "Foot"))
    hip = p0 + np.einsum("tab,b->ta", R0, hip_off)
    v = ankle - hip
    # 1. Knee flexion from the hip-ankle distance (|thigh + Rx(k) shank| falls with k).
    lengths = LEG_LENGTHS_M[side]
    knee = np.interp(np.linalg.norm(v, axis=-1), lengths[::-1], KNEE_GRID_DEG[::-1])
    Rk = rx(knee)
    u = thigh + np.einsum("tab,b->ta", Rk, shank)
    # 2. Aim the leg, knee towards the foot's forward (and up as the leg points forward).
    fwd = np.stack([np.sin(np.radians(foot_yaw)), np.zeros_like(foot_yaw), np.cos(np.radians(foot_yaw))], -1)
    pole = fwd + 2.0 * np.clip(np.sum(_unit(v) * fwd, -1), 0, None)[:, None] * np.array([0.0, 1.0, 0.0])
    W = _basis(v, pole) @ np.swapaxes(_basis(u, np.broadcast_to([0.0, 0.0, 1.0], u.shape)), -1, -2)
    name = f"{side}UpLeg"
    R_hip = joint_matrices(name, clip_angles(name, joint_angles(name, np.swapaxes(R0, -1, -2) @ W)))
    # 3. Foot: world yaw/pitch, expressed below the (possibly clipped) shank.
    shank_w = R0 @ R_hip @ Rk
    F = ry(foot_yaw) @ rx(foot_pitch)
    name = f"{side}Foot"
    R_foot = joint_matrices(name, clip_angles(name, joint_angles(name, np.swapaxes(shank_w, -1, -2) @ F)))
    name = f"{side}ToeBase"
    R_toe = joint_matrices(name, clip_angles(name, np.stack([toe, 0 * toe, 0 * toe], -1)))
    return {f"{side}UpLeg": R_hip, f"{side}Leg": Rk, f"{side}Foot": R_foot, f"{side}ToeBase": R_toe}


def _smooth_below(y: np.ndarray, w: int = 4, sigma: float = 1.5) -> np.ndarray:
    """A smooth curve <= y: running minimum over +-w frames, then a Gaussian of that width."""
    m = sliding_window_view(np.pad(y, w, mode="edge"), 2 * w + 1).min(-1)
    k = np.exp(-0.5 * (np.arange(-w, w + 1) / sigma) ** 2)
    return np.convolve(np.pad(m, w, mode="edge"), k / k.sum(), mode="valid")


def planted_track(c: ClipPlan, side: str) -> tuple[np.ndarray, np.ndarray, list[tuple[Swing, np.ndarray]]]:
    A = np.broadcast_to(c.start_feet[side][0], (c.n, 3)).copy()
    yaw = np.full(c.n, c.start_feet[side][1])
    swings = []
    for sw in sorted((s for s in c.swings if s.side == side), key=lambda s: s.lift_s):
        swings.append((sw, np.flatnonzero((c.t > sw.lift_s) & (c.t < sw.land_s))))
        A[c.t >= sw.land_s], yaw[c.t >= sw.land_s] = sw.land_ankle_m, sw.yaw_deg
    return A, yaw, swings


def _ankle_rolled(A: np.ndarray, yaw: np.ndarray, side: str, theta: np.ndarray) -> np.ndarray:
    """(T, G, 3) ankle positions when the flat foot at A rolls ``theta`` (G,) deg onto its ball."""
    ball_off = OFFSETS[JOINT_INDEX[f"{side}ToeBase"]]
    Ry = ry(yaw)
    ball = A + np.einsum("tab,b->ta", Ry, ball_off)
    r = np.radians(theta)
    rolled = np.stack([np.full_like(r, -ball_off[0]), -ball_off[1] * np.cos(r) + ball_off[2] * np.sin(r),
                       -ball_off[1] * np.sin(r) - ball_off[2] * np.cos(r)], -1)  # fmt: skip  # Rx(theta) @ -ball_off
    return ball[:, None] + rolled[None] @ np.swapaxes(Ry, -1, -2)


def _stance_targets(side: str, R0: np.ndarray, p0: np.ndarray, hip_rel: np.ndarray, A: np.ndarray,
                    yaw: np.ndarray) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """Ankle targets (T, 3) and heel rise (T,) deg of a planted foot: the least roll onto
    the ball that lets the leg reach and keeps ankle dorsiflexion inside LIMITS."""
    fine = np.linspace(0.0, 45.0, 91)
    ank = _ankle_rolled(A, yaw, side, fine)
    ok = np.linalg.norm(ank - (p0 + hip_rel)[:, None], axis=-1) <= REACH_M * 0.999
    fallback = np.where(ok.any(1), np.argmax(ok, 1), 0)
    need, rows = np.zeros(len(A)), np.arange(len(A))
    shank = OFFSETS[JOINT_INDEX[f"{side}Foot"]]
    for _ in range(3):
        allowed = ok & (fine[None] >= need[:, None] - 1e-9)
        first = np.where(allowed.any(1), np.argmax(allowed, 1), fallback)
        target, pitch = ank[rows, first], fine[first]
        legs = solve_leg(side, R0, p0, target, yaw, pitch, -pitch)
        up = -np.einsum("tab,b->ta", R0 @ legs[f"{side}UpLeg"] @ legs[f"{side}Leg"], shank)  # ankle -> knee
        lean = np.degrees(np.arctan2(np.sum(up * heading_forward(yaw), -1), up[:, 1]))
        more = lean + LIMITS["LeftFoot"][0][0] + 2.0  # heel rise that keeps the ankle 2 deg inside its limit
        if not (more > pitch + 0.5).any():
            break
        need = np.maximum(need, more)
    return target, pitch


def pose_legs(c: ClipPlan, R0: np.ndarray, p0: np.ndarray) -> dict[str, np.ndarray]:
    """Lower the pelvis (p0[:, 1], in place) until planted feet are reachable, then IK."""
    feet = {s: planted_track(c, s) for s in SIDES}
    cap = np.full(c.n, np.inf)
    hip_rel = {s: np.einsum("tab,b->ta", R0, OFFSETS[JOINT_INDEX[f"{s}UpLeg"]]) for s in SIDES}
    for side, (A, yaw, swings) in feet.items():
        stance = np.ones(c.n, bool)
        for _, idx in swings:
            stance[idx] = False
        ank = _ankle_rolled(A, yaw, side, HEEL_RISE_DEG)
        hip = p0 + hip_rel[side]
        r2 = np.sum((ank[..., [0, 2]] - hip[:, None, [0, 2]]) ** 2, -1)
        top = ank[..., 1] + np.sqrt(np.clip((0.995 * REACH_M) ** 2 - r2, 0, None)) - hip_rel[side][:, None, 1]
        cap = np.where(stance, np.minimum(cap, top.max(1)), cap)
    p0[:, 1] = _smooth_below(np.minimum(p0[:, 1], cap))
    out: dict[str, np.ndarray] = {}
    for side, (A, yaw, swings) in feet.items():
        target, pitch = _stance_targets(side, R0, p0, hip_rel[side], A, yaw)
        toe = -pitch  # the toes stay flat while the heel is up
        yaw = yaw.copy()
        for sw, idx in swings:
            if not len(idx):
                continue
            n0 = max(idx[0] - 1, 0)
            start, p_start, y_start = target[n0].copy(), pitch[n0], yaw[n0]
            s = (c.t[idx] - sw.lift_s) / (sw.land_s - sw.lift_s)
            es = ease(s, 0, 1)
            fade = 1 - ease(s, 0, 0.5)
            yaw[idx] = y_start + (sw.yaw_deg - y_start) * es
            toe[idx] = toe[n0] * fade
            if sw.kind == "jump":
                target[idx] = start + (sw.land_ankle_m - start) * s[:, None]
                target[idx, 1] += 4 * sw.clearance_m * s * (1 - s) + sw.tuck_m * np.sin(np.pi * s)
                pitch[idx] = p_start * fade + 25 * np.sin(np.pi * s)
            elif sw.kind == "keys":
                assert sw.keys is not None
                k = keys(s, list(sw.keys[:, 0]), list(sw.keys[:, 1:]))
                target[idx] = start + (sw.land_ankle_m - start) * es[:, None] + k[:, :1] * heading_left(y_start) + k[:, 2:3] * heading_forward(y_start)
                target[idx, 1] += k[:, 1]
                pitch[idx] = p_start * fade + k[:, 3]
            else:  # lift first, move, then set down (no dragging near the ground)
                target[idx] = start + (sw.land_ankle_m - start) * ease(s, 0.12, 0.88)[:, None]
                target[idx, 1] += sw.clearance_m * np.sin(np.pi * s)
                pitch[idx] = p_start * fade - 10 * np.sin(np.pi * s)
        out.update(solve_leg(side, R0, p0, target, yaw, pitch, toe))
    return out
