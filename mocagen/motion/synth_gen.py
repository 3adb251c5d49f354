"""Generated motion sets: N distinct procedural clips from a seed (``mocagen motions
synth --n N --seed S``), on the 25-joint skeleton of ``mocagen.motion.synth``.

Clip ``i`` of seed ``S`` comes from ``np.random.default_rng([S, i])`` alone, so it does
not depend on N or on any other clip. A clip is 60-200 frames at 30 fps (lognormal,
median 100) made of 1-3 activities in a row -- walk / jog / run (speed, curved paths,
turns, backwards, side steps), turning on the spot, standing, squats, sitting down /
standing up, bending, lunges, jumps (forward, turning, hops), kicks (front, side, back)
-- with 0-2 gestures over them (``synth_gestures``).

Lower body: the pelvis path and every footstep are planned first; a planted foot stays
where it landed (flat, or rolled onto its ball when the hip is out of reach, the ball
fixed), the pelvis is lowered just enough for the legs to reach, and a two-bone IK
(``synth_pose.solve_leg``) poses the legs. Every angle is clipped into
``synth_pose.LIMITS``.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from mocagen.motion.bvh_write import write_bvh
from mocagen.motion.kinematics import end_site_positions, forward_kinematics
from mocagen.motion.synth import END_SITES, FPS, NAMES, OFFSETS, PARENTS
from mocagen.motion.synth_gestures import (
    SIDES,
    UPPER,
    add,
    add_gestures,
    blend,
    bump,
    ease,
    keys,
    resting_style,
)
from mocagen.motion.synth_pose import LIMITS, J, clip_angles, joint_matrices, reach_m, solve_leg
from mocagen.motion.units import vertical_extent

GENERATOR_VERSION = 1
PRE = 60  # frames simulated before frame 0 (a clip may start mid-stride), then dropped
ANKLE_Y = 0.075  # rest ankle height: a flat foot stands on the ground
REACH = reach_m("Left")
STAND_Y = ANKLE_Y + 0.024 + 0.993 * REACH  # pelvis height when standing, knees soft
_SGN = {"Left": 1.0, "Right": -1.0}
_THETA = np.linspace(0.0, 45.0, 46)  # heel rise (rolling onto the ball), degrees
# kind -> (probability, shortest, longest seconds)
KINDS = {"walk": (0.30, 1.5, 7.0), "run": (0.08, 1.5, 5.0), "turn": (0.05, 1.2, 3.0), "idle": (0.08, 0.8, 3.0),
         "squat": (0.08, 1.4, 4.0), "sit": (0.07, 2.0, 5.0), "bend": (0.07, 1.6, 3.5), "jump": (0.12, 1.2, 3.0),
         "kick": (0.10, 1.3, 2.4), "lunge": (0.05, 2.0, 3.2)}  # fmt: skip
# gait -> (speed m/s, duty factor, step frequency f0 + f1 * v, clearance m, arm swing deg (a0 + a1 * v), elbow deg, lean deg)
GAITS = {"walk": ((0.5, 1.4), 0.62, (1.7, 0.45), (0.04, 0.08), (8.0, 14.0), (-25.0, -10.0), (0.0, 4.0)),
         "run": ((1.8, 3.0), 0.33, (2.3, 0.2), (0.10, 0.20), (25.0, 5.0), (-100.0, -70.0), (5.0, 12.0)),
         "turn": ((0.0, 0.0), 0.62, (1.9, 0.0), (0.04, 0.07), (5.0, 0.0), (-20.0, -10.0), (0.0, 2.0))}  # fmt: skip


def clip_name(seed: int, index: int) -> str:
    return f"synth-{seed}-{index:05d}.bvh"


def _ry(deg: np.ndarray | float) -> np.ndarray:
    r = np.radians(np.atleast_1d(deg))
    c, s, z, o = np.cos(r), np.sin(r), np.zeros_like(r), np.ones_like(r)
    return np.stack([np.stack([c, z, s], -1), np.stack([z, o, z], -1), np.stack([-s, z, c], -1)], -2)


def _fwd(deg: np.ndarray | float) -> np.ndarray:
    r = np.radians(deg)
    return np.stack([np.sin(r), np.zeros_like(r), np.cos(r)], -1)


def _left(deg: np.ndarray | float) -> np.ndarray:
    r = np.radians(deg)
    return np.stack([np.cos(r), np.zeros_like(r), -np.sin(r)], -1)


@dataclass
class _Swing:
    side: str
    t0: float
    t1: float
    land: np.ndarray  # (3,) ankle of the flat foot after landing
    yaw: float
    kind: str = "step"  # step | jump | keys
    clear: float = 0.05  # step: clearance m; jump: flight apex m
    tuck: float = 0.0
    keys: np.ndarray | None = None  # (K, 5): s, lateral, up, forward (m, heading at lift-off), pitch deg


class _Clip:
    """Per-frame plan of one clip on the frame grid -PRE .. T-1 (times from the grid start)."""

    def __init__(self, rng: np.random.Generator, frames: int) -> None:
        n = frames + PRE
        self.rng, self.n, self.t = rng, n, np.arange(n) / FPS
        self.P, self.psi = np.zeros((n, 3)), np.zeros(n)  # pelvis path (y unused), heading deg
        self.off = np.zeros((n, 3))  # pelvis offset: x left, y up, z forward (heading frame)
        self.pitch, self.roll, self.yaw = np.zeros(n), np.zeros(n), np.zeros(n)
        self.pose = resting_style(rng, n)
        self.swings: list[_Swing] = []
        self.pos, self.heading, self.phase, self.v = np.zeros(3), float(rng.uniform(-180, 180)), float(rng.integers(2)) - 0.02, 0.0
        self.next_step = int(np.ceil(self.phase))  # the foot that lifts next: Left on even steps
        self.width, self.toe_out = rng.uniform(0.08, 0.12), rng.uniform(0.0, 10.0)
        self.feet = {s: (self.stance_point(s, self.pos, self.heading), self.heading + _SGN[s] * self.toe_out) for s in SIDES}
        self.feet0 = dict(self.feet)

    def stance_point(self, side: str, P: np.ndarray, psi: float) -> np.ndarray:
        return P + _SGN[side] * self.width * _left(psi) + np.array([0.0, ANKLE_Y, 0.0]) - 0.01 * _fwd(psi)

    def hold(self, a: int, b: int) -> np.ndarray:
        self.P[a:b], self.psi[a:b] = self.pos, self.heading
        return (np.arange(b - a) / FPS)

    def swing(self, sw: _Swing) -> None:
        self.swings.append(sw)
        self.feet[sw.side] = (sw.land, sw.yaw)


def _locomote(c: _Clip, kind: str, a: int, b: int, lead: int, last: bool, moving_next: bool) -> None:
    rng, u = c.rng, c.rng.uniform
    speeds, beta, (f0, f1), clear, (amp0, amp1), elbow, lean = GAITS[kind]
    mode = str(rng.choice(["fwd", "back", "side"], p=[0.8, 0.1, 0.1])) if kind == "walk" and c.v == 0 else "fwd"
    v0 = {"fwd": u(*speeds) if kind != "turn" else 0.0, "back": u(0.4, 1.0), "side": u(0.2, 0.45)}[mode]
    n, sl = b - a, slice(a, b)
    t = np.arange(n) / FPS
    T = max(t[-1], 1 / FPS)
    moving = c.v > 0 or (a == 0 and kind != "turn" and rng.random() < 0.6)
    vs = v0 if (a == 0 and moving) else c.v
    t_go = 0.0 if vs > 0 else lead / FPS
    ramp = max(min(0.8, (T - t_go) / 3), 0.1)
    v = (vs + (v0 - vs) * ease(t, t_go, t_go + ramp)) * (1 + 0.08 * np.sin(2 * np.pi * t / u(2, 5) + u(0, 6.3)))
    if kind == "walk" and mode == "fwd" and rng.random() < 0.3:  # speeds up or slows down
        t1 = u(t_go + ramp, max(t_go + ramp, T - 1.0))
        v *= 1 + (u(*speeds) / max(v0, 1e-6) - 1) * ease(t, t1, t1 + 0.8)
    stop = not moving_next and (not last or rng.random() < 0.3)
    v_go = v.copy()  # steps keep their rhythm while stopping, so the last ones land under the pelvis
    if stop:
        v *= 1 - ease(t, T - ramp - 0.2, T - 0.2)
    # 1. Heading: a gentle curve, maybe one turn; on-the-spot turns for "turn".
    if kind == "turn":
        omega = u(40, 70) * rng.choice([-1, 1]) * bump(t, t_go, t_go + 0.3, T - 0.4, T)
        gate = np.clip(np.abs(omega) / 25, 0, 1)  # steps keep up with the turn (hip twist < ~30 deg)
    else:
        omega = np.full(n, u(-15, 15) * (0.5 if kind == "run" else 1.0) if mode == "fwd" else u(-8, 8))
        if mode == "fwd" and rng.random() < 0.45:
            total = u(30, 100) * (0.6 if kind == "run" else 1.0)
            dt = max(u(1.0, 2.0), total / 50)  # peak turn rate <= ~70 deg/s
            t0 = u(t_go, max(t_go, T - dt))
            shape = bump(t, t0, t0 + 0.3 * dt, t0 + 0.7 * dt, t0 + dt)
            omega += total * rng.choice([-1, 1]) * shape / max(shape.sum() / FPS, 1e-6)
        omega *= np.clip(v / 0.3, 0, 1)
        gate = np.sqrt(np.clip(v_go / 0.25, 0, 1))
    psi = c.heading + np.cumsum(omega) / FPS
    direction = psi + {"fwd": 0.0, "back": 180.0, "side": 90.0 * rng.choice([-1, 1])}[mode]
    P = c.pos + np.cumsum(v[:, None] * _fwd(direction), 0) / FPS
    # 2. Footsteps: foot k lifts at phase k (Left on even k), swings 2(1 - beta) steps, and
    #    lands where the pelvis will be 45% into its stance.
    f = np.maximum((f0 + f1 * v) * gate, 1e-6)
    if vs == 0:  # from standing: the next foot lifts as soon as the pelvis moves
        c.phase = max(c.phase, c.next_step - 0.02)
        c.next_step = int(np.ceil(c.phase))
    phi = c.phase + np.cumsum(f) / FPS
    tt = c.t[a:b]

    def at(ph: float) -> float:
        return float(np.interp(ph, phi, tt)) if ph <= phi[-1] else float(tt[-1] + (ph - phi[-1]) / f[-1])

    swing_ph, k = 2 * (1 - beta), c.next_step
    while k <= phi[-1]:
        t_lift = at(k)
        t_land = max(at(k + swing_ph), t_lift + 0.2)
        if t_land > (tt[-1] - 0.1 if stop else np.inf):
            break
        t_ref = at(k + swing_ph + 0.9 * beta)
        past = max(t_ref - tt[-1], 0.0)  # after this segment: carry on at the final velocity
        P_ref = np.array([np.interp(t_ref, tt, P[:, i]) for i in range(3)]) + past * (P[-1] - P[-2]) * FPS
        psi_ref = float(np.interp(t_ref, tt, psi)) + past * (psi[-1] - psi[-2]) * FPS
        side = SIDES[k % 2]
        psi_mid = float(np.interp(at(k + swing_ph + beta), tt, psi)) + max(at(k + swing_ph + beta) - tt[-1], 0) * (psi[-1] - psi[-2]) * FPS
        c.swing(_Swing(side, t_lift, t_land, c.stance_point(side, P_ref, psi_ref), psi_mid + _SGN[side] * c.toe_out,
                       clear=u(*clear) + 0.01 * v0))  # fmt: skip
        k += 1
    # 3. Arms swing against the legs; pelvis lean, sway and counter-rotating spine.
    g = gate if kind != "turn" else 0.3 * gate
    amp = np.minimum(amp0 + amp1 * v, 50.0) * g
    ph = np.pi * (phi - swing_ph)
    for side in SIDES:
        add(c.pose, f"{side}Arm", np.stack([_SGN[side] * amp * np.cos(ph), 0 * t, 0 * t], -1), np.ones(n), sl)
        blend(c.pose, f"{side}ForeArm", np.array([u(*elbow), 0.0, 0.0]), g, sl)
    yaw_amp = u(3, 8)
    c.pitch[sl] += u(*lean) * (-0.5 if mode == "back" else 1.0) * g
    c.yaw[sl] += -yaw_amp * g * np.cos(ph)
    c.roll[sl] += u(1, 3) * g * np.sin(ph)
    for j in ("Spine1", "Spine2"):
        add(c.pose, j, np.stack([0 * t, 0.5 * yaw_amp * np.cos(ph), 0 * t], -1), g, sl)
    c.off[sl, 1] -= (0.03 if kind == "run" else 0.01) * g
    c.P[sl], c.psi[sl] = P, psi
    c.pos, c.heading, c.phase, c.v, c.next_step = P[-1], float(psi[-1]), float(phi[-1]), 0.0 if stop else float(v[-1]), k


def _envelope(t: np.ndarray, t0: float, t1: float, ramp: float, hold_end: bool) -> np.ndarray:
    return ease(t, t0, t0 + ramp) if hold_end else bump(t, t0, t0 + ramp, t1 - ramp, t1)


def _squat(c: _Clip, a: int, b: int, lead: int, last: bool) -> None:
    u, t = c.rng.uniform, c.hold(a, b)
    t0, T = lead / FPS, t[-1]
    reps = 2 if T - t0 > 2.8 and c.rng.random() < 0.5 else 1
    d = (T - t0) / reps
    amt = np.sum([bump(t, t0 + r * d, t0 + r * d + 0.45 * d, t0 + r * d + 0.55 * d, t0 + (r + 1) * d) for r in range(reps)], 0)
    if last and c.rng.random() < 0.3:
        amt = np.maximum(amt, ease(t, T - 0.55 * d, T - 0.1 * d))
    depth = u(0.15, 0.4)
    c.off[a:b, 1] -= depth * amt
    c.off[a:b, 2] -= depth * u(0.25, 0.5) * amt
    c.pitch[a:b] += u(10, 30) * amt
    add(c.pose, "Spine", np.array([u(5, 15), 0, 0]), amt, slice(a, b))
    if c.rng.random() < 0.5:
        for side in SIDES:
            blend(c.pose, f"{side}Arm", np.array([u(-95, -70), 0, u(0, 20)]), amt, slice(a, b))


def _sit(c: _Clip, a: int, b: int, lead: int, last: bool) -> None:
    u, t = c.rng.uniform, c.hold(a, b)
    t0, T = lead / FPS, t[-1]
    down, up = u(0.8, 1.3), u(0.8, 1.3)
    if a == 0 and c.rng.random() < 0.5:  # starts seated, stands up
        amt = 1 - ease(t, T - up - u(0, 0.5), T - 0.2)
    elif last and c.rng.random() < 0.5:  # sits down and stays
        amt = ease(t, t0, t0 + down)
    else:
        amt = bump(t, t0, t0 + down, T - up, T)
    lean = 4 * amt * (1 - amt) * u(25, 40)
    c.off[a:b, 1] -= u(0.33, 0.42) * amt
    c.off[a:b, 2] -= u(0.16, 0.24) * amt
    c.pitch[a:b] += 0.6 * lean + u(-8, 5) * amt
    add(c.pose, "Spine", np.array([1.0, 0, 0]), 0.25 * lean, slice(a, b))
    add(c.pose, "Spine1", np.array([1.0, 0, 0]), 0.15 * lean + u(-3, 8) * amt, slice(a, b))
    if c.rng.random() < 0.6:  # hands on the thighs
        for side in SIDES:
            blend(c.pose, f"{side}Arm", np.array([u(-45, -25), 0, u(-10, 0)]), amt, slice(a, b))
            blend(c.pose, f"{side}ForeArm", np.array([u(-70, -40), 0, 0]), amt, slice(a, b))


def _bend(c: _Clip, a: int, b: int, lead: int, last: bool) -> None:
    u, t = c.rng.uniform, c.hold(a, b)
    t0, T = lead / FPS, t[-1]
    amt = _envelope(t, t0, T, min(0.9, (T - t0) / 2.5), last and c.rng.random() < 0.3)
    pitch, spine = u(30, 60), u(5, 18)
    c.pitch[a:b] += pitch * amt
    c.off[a:b, 2] -= u(0.06, 0.14) * amt
    c.off[a:b, 1] -= u(0.0, 0.06) * amt
    for j in ("Spine", "Spine1", "Spine2"):
        add(c.pose, j, np.array([spine, 0, 0]), amt, slice(a, b))
    for side in SIDES:  # arms hang down
        add(c.pose, f"{side}Arm", np.array([-0.85 * (pitch + 3 * spine), 0, 0]), amt, slice(a, b))
    add(c.pose, "Neck", np.array([-u(10, 30), 0, 0]), amt, slice(a, b))


def _lunge(c: _Clip, a: int, b: int, lead: int, last: bool) -> None:
    u, t = c.rng.uniform, c.hold(a, b)
    t0, T = lead / FPS + u(0.05, 0.25), t[-1]
    side = SIDES[int(c.rng.integers(2))]
    A, yaw = c.feet[side]
    L, step = u(0.35, 0.55), u(0.45, 0.6)
    stay = last and c.rng.random() < 0.4
    c.swing(_Swing(side, c.t[a] + t0, c.t[a] + t0 + step, A + L * _fwd(c.heading), yaw, clear=u(0.05, 0.09)))
    back = T - step - 0.1
    if not stay:
        c.swing(_Swing(side, c.t[a] + back, c.t[a] + back + step, A, yaw, clear=u(0.05, 0.09)))
    amt = _envelope(t, t0 + 0.6 * step, back + 0.3 * step, 0.4, stay)
    c.off[a:b, 2] += L * 0.45 * amt
    c.off[a:b, 1] -= u(0.06, 0.14) * amt
    c.pitch[a:b] += u(0, 10) * amt


def _jump(c: _Clip, a: int, b: int, lead: int, last: bool) -> None:
    u, rng, t = c.rng.uniform, c.rng, c.hold(a, b)
    t0, T = lead / FPS + u(0.0, 0.15), t[-1]
    hops = 1 if rng.random() < 0.7 else int(rng.integers(2, 4))
    big = hops == 1
    crouch = np.zeros_like(t)
    while hops and t0 < T:
        dc, tf, da = u(0.25, 0.4), (u(0.3, 0.55) if big else u(0.22, 0.32)), u(0.3, 0.5)
        if t0 + dc + tf + da > T:
            break
        dist = u(0.1, 0.8) if rng.random() < 0.5 else 0.0
        turn = u(-180, 180) if big and rng.random() < 0.3 else 0.0
        toff, tland = t0 + dc, t0 + dc + tf
        apex = 9.81 * tf**2 / 8
        fl = (t > toff) & (t < tland)
        s = (t[fl] - toff) / tf
        crouch += u(0.1, 0.25) * bump(t, t0, t0 + 0.6 * dc, t0 + 0.6 * dc, toff)
        crouch += u(0.06, 0.18) * bump(t, tland, tland + 0.35 * da, tland + 0.35 * da, tland + da)
        c.off[a:b, 1][fl] += 4 * apex * s * (1 - s)
        P1, psi1 = c.pos + dist * _fwd(c.heading), c.heading + turn
        after = t >= tland
        c.P[a:b][fl] = c.pos + (P1 - c.pos) * s[:, None]
        c.psi[a:b][fl] = c.heading + turn * ease(s, 0, 1)
        c.P[a:b][after], c.psi[a:b][after] = P1, psi1
        for side in SIDES:
            A, yaw = c.feet[side]
            rel = _ry(-c.heading)[0] @ (A - c.pos)
            c.swing(_Swing(side, c.t[a] + toff, c.t[a] + tland, P1 + _ry(psi1)[0] @ rel, yaw + turn, "jump", apex, u(0, 0.15)))
        arms = np.zeros_like(t)
        arms[fl] = np.sin(np.pi * s)
        for side in SIDES:
            blend(c.pose, f"{side}Arm", np.array([u(-160, -100), 0, u(10, 30)]), arms, slice(a, b))
        c.pos, c.heading, t0 = P1, psi1, tland + da
        hops -= 1
    c.off[a:b, 1] -= crouch
    c.off[a:b, 2] -= 0.4 * crouch
    c.pitch[a:b] += u(60, 120) * crouch
    for side in SIDES:
        add(c.pose, f"{side}Arm", np.array([u(100, 200), 0, 0]), crouch, slice(a, b))


def _kick(c: _Clip, a: int, b: int, lead: int, last: bool) -> None:
    u, rng, t = c.rng.uniform, c.rng, c.hold(a, b)
    t0, T = lead / FPS + u(0.05, 0.2), t[-1]
    side = SIDES[int(rng.integers(2))]
    sgn, style = _SGN[side], str(rng.choice(["front", "side", "back"], p=[0.55, 0.25, 0.2]))
    dk = min(u(0.6, 1.0), T - t0 - 0.6)
    A, yaw = c.feet[side]
    if style == "front":
        up, lat, fwd, pitch = u(0.3, 0.75), 0.0, u(0.4, 0.6), u(20, 45)
        add(c.pose, "Spine", np.array([-u(5, 15), 0, 0]), np.ones(b - a), slice(a, b))
    elif style == "side":
        up, lat, fwd, pitch = u(0.25, 0.5), sgn * u(0.3, 0.5), 0.1, u(0, 20)
    else:
        up, lat, fwd, pitch = u(0.2, 0.45), 0.0, -u(0.2, 0.4), u(10, 30)
    k = np.array([[0, 0, 0, 0, 0], [0.3, 0.3 * lat, 0.3, 0.15 * max(fwd, 0), 0.5 * pitch], [0.55, lat, up, fwd, pitch],
                  [0.8, 0.3 * lat, 0.3, 0.1 * max(fwd, 0), 0.5 * pitch], [1, 0, 0, 0, 0]])  # fmt: skip
    c.swing(_Swing(side, c.t[a] + t0 + 0.3, c.t[a] + t0 + 0.3 + dk, A, yaw, "keys", keys=k))
    env = bump(t, t0, t0 + 0.3, t0 + 0.3 + dk, t0 + 0.6 + dk)
    c.off[a:b, 0] -= sgn * u(0.05, 0.08) * env  # weight over the standing foot
    if style == "side":
        add(c.pose, "Spine", np.array([0, 0, sgn * u(10, 20)]), env, slice(a, b))
    elif style == "back":
        add(c.pose, "Spine", np.array([u(10, 25), 0, 0]), env, slice(a, b))
    for s in SIDES:  # arms out for balance
        blend(c.pose, f"{s}Arm", np.array([u(-40, 0), 0, u(30, 60)]), 0.7 * env, slice(a, b))


def _idle(c: _Clip, a: int, b: int, lead: int, last: bool) -> None:
    u, t = c.rng.uniform, c.hold(a, b)
    w = _envelope(t, 0, t[-1], min(0.5, t[-1] / 3 + 1e-3), last)
    sway = np.sin(2 * np.pi * t / u(2, 4) + u(0, 6.3))
    c.off[a:b, 0] += u(0.01, 0.04) * sway * w
    c.roll[a:b] += u(1, 3) * sway * w


_ACTIVITIES = {"idle": _idle, "squat": _squat, "sit": _sit, "bend": _bend, "lunge": _lunge, "jump": _jump, "kick": _kick}


def _program(rng: np.random.Generator, frames: int) -> list[tuple[str, float, float]]:
    """Activities (kind, start s, end s) filling ``frames`` frames."""
    total, t = frames / FPS, 0.0
    out: list[tuple[str, float, float]] = []
    while total - t > 1e-6:
        left = total - t
        moving = bool(out) and out[-1][0] in GAITS  # one locomotion at a time: it ends standing
        ok = [k for k, (_, lo, _) in KINDS.items() if lo <= left and not (moving and k in GAITS)] or ["idle"]
        p = np.array([KINDS[k][0] for k in ok])
        kind = ok[int(rng.choice(len(ok), p=p / p.sum()))]
        lo, hi = KINDS[kind][1:]
        dur = rng.uniform(min(lo, left), min(hi, left))
        dur = left if left - dur < 0.8 else dur
        out.append((kind, t, t + dur))
        t += dur
    return out


def _smooth_below(y: np.ndarray, w: int = 4, sigma: float = 1.5) -> np.ndarray:
    """A smooth curve <= y: running minimum over +-w frames, then a Gaussian of that width."""
    m = sliding_window_view(np.pad(y, w, mode="edge"), 2 * w + 1).min(-1)
    k = np.exp(-0.5 * (np.arange(-w, w + 1) / sigma) ** 2)
    return np.convolve(np.pad(m, w, mode="edge"), k / k.sum(), mode="valid")


def _planted(c: _Clip, side: str) -> tuple[np.ndarray, np.ndarray, list[tuple[_Swing, np.ndarray]]]:
    A = np.broadcast_to(c.feet0[side][0], (c.n, 3)).copy()
    yaw = np.full(c.n, c.feet0[side][1])
    swings = []
    for sw in sorted((s for s in c.swings if s.side == side), key=lambda s: s.t0):
        swings.append((sw, np.flatnonzero((c.t > sw.t0) & (c.t < sw.t1))))
        A[c.t >= sw.t1], yaw[c.t >= sw.t1] = sw.land, sw.yaw
    return A, yaw, swings


def _ankle_rolled(A: np.ndarray, yaw: np.ndarray, side: str, theta: np.ndarray) -> np.ndarray:
    """(T, G, 3) ankle positions when the flat foot at A rolls ``theta`` (G,) deg onto its ball."""
    ball_off = OFFSETS[J[f"{side}ToeBase"]]
    Ry = _ry(yaw)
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
    ok = np.linalg.norm(ank - (p0 + hip_rel)[:, None], axis=-1) <= REACH * 0.999
    fallback = np.where(ok.any(1), np.argmax(ok, 1), 0)
    need, rows = np.zeros(len(A)), np.arange(len(A))
    shank = OFFSETS[J[f"{side}Foot"]]
    for _ in range(3):
        allowed = ok & (fine[None] >= need[:, None] - 1e-9)
        first = np.where(allowed.any(1), np.argmax(allowed, 1), fallback)
        target, pitch = ank[rows, first], fine[first]
        legs = solve_leg(side, R0, p0, target, yaw, pitch, -pitch)
        up = -np.einsum("tab,b->ta", R0 @ legs[f"{side}UpLeg"] @ legs[f"{side}Leg"], shank)  # ankle -> knee
        lean = np.degrees(np.arctan2(np.sum(up * _fwd(yaw), -1), up[:, 1]))
        more = lean + LIMITS["LeftFoot"][0][0] + 2.0  # heel rise that keeps the ankle 2 deg inside its limit
        if not (more > pitch + 0.5).any():
            break
        need = np.maximum(need, more)
    return target, pitch


def _legs(c: _Clip, R0: np.ndarray, p0: np.ndarray) -> dict[str, np.ndarray]:
    """Lower the pelvis (p0[:, 1], in place) until planted feet are reachable, then IK."""
    feet = {s: _planted(c, s) for s in SIDES}
    cap = np.full(c.n, np.inf)
    hip_rel = {s: np.einsum("tab,b->ta", R0, OFFSETS[J[f"{s}UpLeg"]]) for s in SIDES}
    for side, (A, yaw, swings) in feet.items():
        stance = np.ones(c.n, bool)
        for _, idx in swings:
            stance[idx] = False
        ank = _ankle_rolled(A, yaw, side, _THETA)
        hip = p0 + hip_rel[side]
        r2 = np.sum((ank[..., [0, 2]] - hip[:, None, [0, 2]]) ** 2, -1)
        top = ank[..., 1] + np.sqrt(np.clip((0.995 * REACH) ** 2 - r2, 0, None)) - hip_rel[side][:, None, 1]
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
            s = (c.t[idx] - sw.t0) / (sw.t1 - sw.t0)
            es = ease(s, 0, 1)
            fade = 1 - ease(s, 0, 0.5)
            yaw[idx] = y_start + (sw.yaw - y_start) * es
            toe[idx] = toe[n0] * fade
            if sw.kind == "jump":
                target[idx] = start + (sw.land - start) * s[:, None]
                target[idx, 1] += 4 * sw.clear * s * (1 - s) + sw.tuck * np.sin(np.pi * s)
                pitch[idx] = p_start * fade + 25 * np.sin(np.pi * s)
            elif sw.kind == "keys":
                assert sw.keys is not None
                k = keys(s, list(sw.keys[:, 0]), list(sw.keys[:, 1:]))
                target[idx] = start + (sw.land - start) * es[:, None] + k[:, :1] * _left(y_start) + k[:, 2:3] * _fwd(y_start)
                target[idx, 1] += k[:, 1]
                pitch[idx] = p_start * fade + k[:, 3]
            else:  # lift first, move, then set down (no dragging near the ground)
                target[idx] = start + (sw.land - start) * ease(s, 0.12, 0.88)[:, None]
                target[idx, 1] += sw.clear * np.sin(np.pi * s)
                pitch[idx] = p_start * fade - 10 * np.sin(np.pi * s)
        out.update(solve_leg(side, R0, p0, target, yaw, pitch, toe))
    return out


MIN_EXTENT_M = 1.15  # BVH has no unit field: readers infer cm from the body's median height


def _median_extent(rot: np.ndarray, root: np.ndarray) -> float:
    """The body height the BVH reader's unit inference sees (same frame sampling)."""
    sel = slice(None, None, max(1, len(rot) // 64))
    wr, wp = forward_kinematics(PARENTS, rot[sel], root[sel], OFFSETS)
    sites = end_site_positions(wr, wp, np.array(list(END_SITES)), np.array(list(END_SITES.values())))
    return vertical_extent(np.concatenate([wp, sites], 1))


def generate_clip(seed: int, index: int) -> tuple[np.ndarray, np.ndarray, dict[str, object]]:
    """Clip ``index`` of set ``seed``: local rotations (T, 25, 3, 3), root translation
    (T, 3) metres, and what it holds ({"frames", "activities", "gestures", "attempt"}).
    Drawn from ``default_rng([seed, index])``; a clip whose median body height would be
    under MIN_EXTENT_M (bent over most of the time: read as inches) is drawn again from
    ``default_rng([seed, index, attempt])``, attempt = 1, 2, 3."""
    for attempt in range(4):
        rng = np.random.default_rng([int(seed), int(index)] + ([attempt] if attempt else []))
        rot, root, info = _draw_clip(rng)
        if attempt == 3 or _median_extent(rot, root) >= MIN_EXTENT_M:
            return rot, root, {**info, "attempt": attempt}
    raise AssertionError("unreachable")


def _draw_clip(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, dict[str, object]]:
    frames = int(np.clip(np.round(rng.lognormal(np.log(100.0), 0.35)), 60, 200))
    c = _Clip(rng, frames)
    program = _program(rng, frames)
    bounds = [0] + [PRE + int(round(t1 * FPS)) for _, _, t1 in program]
    bounds[-1] = c.n
    for i, (kind, _, _) in enumerate(program):
        a, b = bounds[i], bounds[i + 1]
        lead, last = (PRE if i == 0 else 0), i == len(program) - 1
        if kind in GAITS:
            nxt = program[i + 1][0] if not last else None
            _locomote(c, kind, a, b, lead, last, nxt in ("walk", "run"))
        else:
            _ACTIVITIES[kind](c, a, b, lead, last)
    gestures = add_gestures(rng, c.pose, PRE, c.n)
    heading = (c.psi + c.yaw + 180.0) % 360.0 - 180.0  # free, but written in [-180, 180)
    hips = clip_angles("Hips", np.stack([c.pitch, heading, c.roll], -1))
    R0 = joint_matrices("Hips", hips)
    p0 = c.P + c.off[:, :1] * _left(c.psi) + c.off[:, 2:] * _fwd(c.psi)
    p0[:, 1] = STAND_Y + c.off[:, 1]
    rot = np.broadcast_to(np.eye(3), (c.n, len(NAMES), 3, 3)).copy()
    rot[:, 0] = R0
    for name, R in _legs(c, R0, p0).items():
        rot[:, J[name]] = R
    add(c.pose, "Neck", np.array([-0.3, 0, 0]), np.clip(c.pitch, 0, None), slice(None))  # keep looking ahead
    for name in UPPER:
        rot[:, J[name]] = joint_matrices(name, clip_angles(name, c.pose[name]))
    info = {"frames": frames, "activities": [k for k, _, _ in program], "gestures": gestures}
    return rot[PRE:], p0[PRE:], info


def write_clip(out_dir: str | os.PathLike[str], seed: int, index: int) -> Path:
    """Write clip ``index`` of set ``seed`` as ``<out_dir>/synth-<seed>-<index:05d>.bvh`` (atomically)."""
    rot, root, _ = generate_clip(seed, index)
    return write_bvh(Path(out_dir) / clip_name(seed, index), NAMES, PARENTS, OFFSETS, rot, root, FPS, END_SITES)


def _write_many(args: tuple[str, int, list[int]]) -> list[Path]:
    out_dir, seed, indices = args
    return [write_clip(out_dir, seed, i) for i in indices]


def write_generated(out_dir: str | os.PathLike[str], n: int, seed: int, start: int = 0, workers: int = 1,
                    skip_existing: bool = False) -> list[Path]:  # fmt: skip
    """Write clips ``start .. start + n - 1`` of set ``seed`` into ``out_dir``; returns their
    paths in index order. ``workers`` > 1 spreads them over processes (same bytes);
    ``skip_existing`` keeps files already there (a cache)."""
    paths = [Path(out_dir) / clip_name(seed, i) for i in range(start, start + n)]
    todo = [start + k for k, p in enumerate(paths) if not (skip_existing and p.is_file())]
    if workers <= 1 or len(todo) < 64:
        _write_many((str(out_dir), seed, todo))
        return paths
    from concurrent.futures import ProcessPoolExecutor

    chunks = [todo[k::workers * 4] for k in range(workers * 4)]
    with ProcessPoolExecutor(workers) as pool:
        list(pool.map(_write_many, [(str(out_dir), seed, c) for c in chunks if c]))
    return paths
