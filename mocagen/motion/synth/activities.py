"""Activities of the generated motion sets: a clip is 1-3 activities in a row (``program``)
-- walk / jog / run (speed, curved paths, turns, backwards, side steps), turning on the
spot, standing, squats, sitting down / standing up, bending, lunges, jumps (forward,
turning, hops), kicks (front, side, back). Each one fills its frames of the clip's
``ClipPlan``: the pelvis path and heading, every footstep (``Swing``), the pelvis offset
and tilt and the upper-body layer; ``mocagen.motion.synth.feet`` then poses the legs.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from mocagen.motion.synth.curves import bump, ease
from mocagen.motion.synth.gestures import resting_style
from mocagen.motion.synth.pose import add, blend, heading_forward, heading_left, ry
from mocagen.motion.synth.skeleton import ANKLE_Y_M, FPS, SIDE_SIGN, SIDES

LEAD_IN_FRAMES = 60  # frames simulated before frame 0 (a clip may start mid-stride), then dropped


class ActivityOdds(NamedTuple):
    """How often an activity is drawn and how long it lasts."""

    probability: float
    shortest_s: float
    longest_s: float


KINDS: dict[str, ActivityOdds] = {
    "walk": ActivityOdds(0.30, 1.5, 7.0), "run": ActivityOdds(0.08, 1.5, 5.0), "turn": ActivityOdds(0.05, 1.2, 3.0),
    "idle": ActivityOdds(0.08, 0.8, 3.0), "squat": ActivityOdds(0.08, 1.4, 4.0), "sit": ActivityOdds(0.07, 2.0, 5.0),
    "bend": ActivityOdds(0.07, 1.6, 3.5), "jump": ActivityOdds(0.12, 1.2, 3.0), "kick": ActivityOdds(0.10, 1.3, 2.4),
    "lunge": ActivityOdds(0.05, 2.0, 3.2),
}  # fmt: skip


class Gait(NamedTuple):
    """A locomotion style. Ranges are uniform [low, high] draws per activity; the step
    frequency and the arm swing grow with the speed v (m/s): base + per_mps * v."""

    speed_mps: tuple[float, float]
    duty_factor: float  # fraction of a stride a foot is on the ground
    step_hz: float  # step frequency at v = 0
    step_hz_per_mps: float
    clearance_m: tuple[float, float]  # swing foot height over the ground
    arm_swing_deg: float  # arm swing amplitude at v = 0
    arm_swing_deg_per_mps: float
    elbow_deg: tuple[float, float]  # forearm flexion (negative bends the elbow)
    lean_deg: tuple[float, float]  # forward pelvis pitch


GAITS: dict[str, Gait] = {
    "walk": Gait((0.5, 1.4), 0.62, 1.7, 0.45, (0.04, 0.08), 8.0, 14.0, (-25.0, -10.0), (0.0, 4.0)),
    "run": Gait((1.8, 3.0), 0.33, 2.3, 0.2, (0.10, 0.20), 25.0, 5.0, (-100.0, -70.0), (5.0, 12.0)),
    "turn": Gait((0.0, 0.0), 0.62, 1.9, 0.0, (0.04, 0.07), 5.0, 0.0, (-20.0, -10.0), (0.0, 2.0)),
}


@dataclass
class Swing:
    """One foot off the ground, from lift-off to landing (seconds from the plan's grid start)."""

    side: str
    lift_s: float
    land_s: float
    land_ankle_m: np.ndarray  # (3,) ankle of the flat foot after landing
    yaw_deg: float  # heading of the foot after landing
    kind: str = "step"  # step | jump | keys
    clearance_m: float = 0.05  # step: clearance; jump: flight apex
    tuck_m: float = 0.0  # jump: extra lift of the foot at mid-flight
    keys: np.ndarray | None = None  # (K, 5): s, lateral, up, forward (m, heading at lift-off), pitch deg


class ClipPlan:
    """Per-frame plan of one clip on the frame grid -LEAD_IN_FRAMES .. T-1 (``t``: seconds
    from the grid start, ``n`` frames), filled in by the activities in turn.

    Per frame: ``path_m`` (n, 3) pelvis ground path (y unused), ``heading_deg`` (n,),
    ``offset_m`` (n, 3) pelvis offset in the heading frame (x left, y up, z forward),
    ``pitch_deg`` / ``roll_deg`` / ``yaw_deg`` (n,) of the pelvis, ``pose`` the upper-body
    layer (``pose.JointAngles``), ``swings`` every foot's flights. Where the planned part
    ends (the next activity starts there): ``end_position_m``, ``end_heading_deg``,
    ``end_phase`` (step phase: foot k lifts at phase k), ``end_speed_mps``, ``next_step``;
    ``planted`` side -> (ankle (3,), yaw deg) of each foot's last landing, ``start_feet``
    the same at the start.
    """

    def __init__(self, rng: np.random.Generator, frames: int) -> None:
        n = frames + LEAD_IN_FRAMES
        self.rng, self.n, self.t = rng, n, np.arange(n) / FPS
        self.path_m, self.heading_deg = np.zeros((n, 3)), np.zeros(n)
        self.offset_m = np.zeros((n, 3))
        self.pitch_deg, self.roll_deg, self.yaw_deg = np.zeros(n), np.zeros(n), np.zeros(n)
        self.pose = resting_style(rng, n)
        self.swings: list[Swing] = []
        # the random draws in this order: upper-body style, heading, first foot, stance width, toe-out
        self.end_position_m = np.zeros(3)
        self.end_heading_deg = float(rng.uniform(-180, 180))
        self.end_phase = float(rng.integers(2)) - 0.02
        self.end_speed_mps = 0.0
        self.next_step = int(np.ceil(self.end_phase))  # the foot that lifts next: Left on even steps
        self.stance_width_m, self.toe_out_deg = rng.uniform(0.08, 0.12), rng.uniform(0.0, 10.0)
        self.planted = {s: (self.stance_point(s, self.end_position_m, self.end_heading_deg),
                            self.end_heading_deg + SIDE_SIGN[s] * self.toe_out_deg) for s in SIDES}
        self.start_feet = dict(self.planted)

    def stance_point(self, side: str, pelvis_m: np.ndarray, heading_deg: float) -> np.ndarray:
        """(3,) ankle of the ``side`` foot standing flat under a pelvis at ``pelvis_m`` (ground
        path) facing ``heading_deg``: half the stance width to its side, 1 cm back."""
        return (pelvis_m + SIDE_SIGN[side] * self.stance_width_m * heading_left(heading_deg)
                + np.array([0.0, ANKLE_Y_M, 0.0]) - 0.01 * heading_forward(heading_deg))

    def hold(self, a: int, b: int) -> np.ndarray:
        """Stand where the plan ends over frames [a, b); returns their times from a, seconds."""
        self.path_m[a:b], self.heading_deg[a:b] = self.end_position_m, self.end_heading_deg
        return (np.arange(b - a) / FPS)

    def swing(self, sw: Swing) -> None:
        """Add a foot's flight; the foot is planted where it lands."""
        self.swings.append(sw)
        self.planted[sw.side] = (sw.land_ankle_m, sw.yaw_deg)


def locomote(c: ClipPlan, kind: str, a: int, b: int, lead: int, last: bool, moving_next: bool) -> None:
    """Plan a gait (``GAITS[kind]``) over frames [a, b): heading, pelvis path, footsteps,
    arm swing and pelvis sway. ``lead``: frames before the clip's frame 0 in [a, b);
    ``last``: the clip's last activity; ``moving_next``: the next one walks or runs on."""
    rng, u = c.rng, c.rng.uniform
    gait = GAITS[kind]
    speeds, beta, clear, elbow, lean = gait.speed_mps, gait.duty_factor, gait.clearance_m, gait.elbow_deg, gait.lean_deg
    f0, f1 = gait.step_hz, gait.step_hz_per_mps
    amp0, amp1 = gait.arm_swing_deg, gait.arm_swing_deg_per_mps
    mode = str(rng.choice(["fwd", "back", "side"], p=[0.8, 0.1, 0.1])) if kind == "walk" and c.end_speed_mps == 0 else "fwd"
    v0 = {"fwd": u(*speeds) if kind != "turn" else 0.0, "back": u(0.4, 1.0), "side": u(0.2, 0.45)}[mode]
    n, sl = b - a, slice(a, b)
    t = np.arange(n) / FPS
    T = max(t[-1], 1 / FPS)
    moving = c.end_speed_mps > 0 or (a == 0 and kind != "turn" and rng.random() < 0.6)
    vs = v0 if (a == 0 and moving) else c.end_speed_mps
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
    psi = c.end_heading_deg + np.cumsum(omega) / FPS
    direction = psi + {"fwd": 0.0, "back": 180.0, "side": 90.0 * rng.choice([-1, 1])}[mode]
    P = c.end_position_m + np.cumsum(v[:, None] * heading_forward(direction), 0) / FPS
    # 2. Footsteps: foot k lifts at phase k (Left on even k), swings 2(1 - beta) steps, and
    #    lands where the pelvis will be 45% into its stance.
    f = np.maximum((f0 + f1 * v) * gate, 1e-6)
    if vs == 0:  # from standing: the next foot lifts as soon as the pelvis moves
        c.end_phase = max(c.end_phase, c.next_step - 0.02)
        c.next_step = int(np.ceil(c.end_phase))
    phi = c.end_phase + np.cumsum(f) / FPS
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
        c.swing(Swing(side, t_lift, t_land, c.stance_point(side, P_ref, psi_ref), psi_mid + SIDE_SIGN[side] * c.toe_out_deg,
                       clearance_m=u(*clear) + 0.01 * v0))  # fmt: skip
        k += 1
    # 3. Arms swing against the legs; pelvis lean, sway and counter-rotating spine.
    g = gate if kind != "turn" else 0.3 * gate
    amp = np.minimum(amp0 + amp1 * v, 50.0) * g
    ph = np.pi * (phi - swing_ph)
    for side in SIDES:
        add(c.pose, f"{side}Arm", np.stack([SIDE_SIGN[side] * amp * np.cos(ph), 0 * t, 0 * t], -1), np.ones(n), sl)
        blend(c.pose, f"{side}ForeArm", np.array([u(*elbow), 0.0, 0.0]), g, sl)
    yaw_amp = u(3, 8)
    c.pitch_deg[sl] += u(*lean) * (-0.5 if mode == "back" else 1.0) * g
    c.yaw_deg[sl] += -yaw_amp * g * np.cos(ph)
    c.roll_deg[sl] += u(1, 3) * g * np.sin(ph)
    for j in ("Spine1", "Spine2"):
        add(c.pose, j, np.stack([0 * t, 0.5 * yaw_amp * np.cos(ph), 0 * t], -1), g, sl)
    c.offset_m[sl, 1] -= (0.03 if kind == "run" else 0.01) * g
    c.path_m[sl], c.heading_deg[sl] = P, psi
    c.end_position_m, c.end_heading_deg, c.end_phase, c.end_speed_mps, c.next_step = P[-1], float(psi[-1]), float(phi[-1]), 0.0 if stop else float(v[-1]), k


def _envelope(t: np.ndarray, t0: float, t1: float, ramp: float, hold_end: bool) -> np.ndarray:
    return ease(t, t0, t0 + ramp) if hold_end else bump(t, t0, t0 + ramp, t1 - ramp, t1)


def _squat(c: ClipPlan, a: int, b: int, lead: int, last: bool) -> None:
    u, t = c.rng.uniform, c.hold(a, b)
    t0, T = lead / FPS, t[-1]
    reps = 2 if T - t0 > 2.8 and c.rng.random() < 0.5 else 1
    d = (T - t0) / reps
    amt = np.sum([bump(t, t0 + r * d, t0 + r * d + 0.45 * d, t0 + r * d + 0.55 * d, t0 + (r + 1) * d) for r in range(reps)], 0)
    if last and c.rng.random() < 0.3:
        amt = np.maximum(amt, ease(t, T - 0.55 * d, T - 0.1 * d))
    depth = u(0.15, 0.4)
    c.offset_m[a:b, 1] -= depth * amt
    c.offset_m[a:b, 2] -= depth * u(0.25, 0.5) * amt
    c.pitch_deg[a:b] += u(10, 30) * amt
    add(c.pose, "Spine", np.array([u(5, 15), 0, 0]), amt, slice(a, b))
    if c.rng.random() < 0.5:
        for side in SIDES:
            blend(c.pose, f"{side}Arm", np.array([u(-95, -70), 0, u(0, 20)]), amt, slice(a, b))


def _sit(c: ClipPlan, a: int, b: int, lead: int, last: bool) -> None:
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
    c.offset_m[a:b, 1] -= u(0.33, 0.42) * amt
    c.offset_m[a:b, 2] -= u(0.16, 0.24) * amt
    c.pitch_deg[a:b] += 0.6 * lean + u(-8, 5) * amt
    add(c.pose, "Spine", np.array([1.0, 0, 0]), 0.25 * lean, slice(a, b))
    add(c.pose, "Spine1", np.array([1.0, 0, 0]), 0.15 * lean + u(-3, 8) * amt, slice(a, b))
    if c.rng.random() < 0.6:  # hands on the thighs
        for side in SIDES:
            blend(c.pose, f"{side}Arm", np.array([u(-45, -25), 0, u(-10, 0)]), amt, slice(a, b))
            blend(c.pose, f"{side}ForeArm", np.array([u(-70, -40), 0, 0]), amt, slice(a, b))


def _bend(c: ClipPlan, a: int, b: int, lead: int, last: bool) -> None:
    u, t = c.rng.uniform, c.hold(a, b)
    t0, T = lead / FPS, t[-1]
    amt = _envelope(t, t0, T, min(0.9, (T - t0) / 2.5), last and c.rng.random() < 0.3)
    pitch, spine = u(30, 60), u(5, 18)
    c.pitch_deg[a:b] += pitch * amt
    c.offset_m[a:b, 2] -= u(0.06, 0.14) * amt
    c.offset_m[a:b, 1] -= u(0.0, 0.06) * amt
    for j in ("Spine", "Spine1", "Spine2"):
        add(c.pose, j, np.array([spine, 0, 0]), amt, slice(a, b))
    for side in SIDES:  # arms hang down
        add(c.pose, f"{side}Arm", np.array([-0.85 * (pitch + 3 * spine), 0, 0]), amt, slice(a, b))
    add(c.pose, "Neck", np.array([-u(10, 30), 0, 0]), amt, slice(a, b))


def _lunge(c: ClipPlan, a: int, b: int, lead: int, last: bool) -> None:
    u, t = c.rng.uniform, c.hold(a, b)
    t0, T = lead / FPS + u(0.05, 0.25), t[-1]
    side = SIDES[int(c.rng.integers(2))]
    A, yaw = c.planted[side]
    L, step = u(0.35, 0.55), u(0.45, 0.6)
    stay = last and c.rng.random() < 0.4
    c.swing(Swing(side, c.t[a] + t0, c.t[a] + t0 + step, A + L * heading_forward(c.end_heading_deg), yaw, clearance_m=u(0.05, 0.09)))
    back = T - step - 0.1
    if not stay:
        c.swing(Swing(side, c.t[a] + back, c.t[a] + back + step, A, yaw, clearance_m=u(0.05, 0.09)))
    amt = _envelope(t, t0 + 0.6 * step, back + 0.3 * step, 0.4, stay)
    c.offset_m[a:b, 2] += L * 0.45 * amt
    c.offset_m[a:b, 1] -= u(0.06, 0.14) * amt
    c.pitch_deg[a:b] += u(0, 10) * amt


def _jump(c: ClipPlan, a: int, b: int, lead: int, last: bool) -> None:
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
        c.offset_m[a:b, 1][fl] += 4 * apex * s * (1 - s)
        P1, psi1 = c.end_position_m + dist * heading_forward(c.end_heading_deg), c.end_heading_deg + turn
        after = t >= tland
        c.path_m[a:b][fl] = c.end_position_m + (P1 - c.end_position_m) * s[:, None]
        c.heading_deg[a:b][fl] = c.end_heading_deg + turn * ease(s, 0, 1)
        c.path_m[a:b][after], c.heading_deg[a:b][after] = P1, psi1
        for side in SIDES:
            A, yaw = c.planted[side]
            rel = ry(-c.end_heading_deg)[0] @ (A - c.end_position_m)
            c.swing(Swing(side, c.t[a] + toff, c.t[a] + tland, P1 + ry(psi1)[0] @ rel, yaw + turn, "jump", apex, u(0, 0.15)))
        arms = np.zeros_like(t)
        arms[fl] = np.sin(np.pi * s)
        for side in SIDES:
            blend(c.pose, f"{side}Arm", np.array([u(-160, -100), 0, u(10, 30)]), arms, slice(a, b))
        c.end_position_m, c.end_heading_deg, t0 = P1, psi1, tland + da
        hops -= 1
    c.offset_m[a:b, 1] -= crouch
    c.offset_m[a:b, 2] -= 0.4 * crouch
    c.pitch_deg[a:b] += u(60, 120) * crouch
    for side in SIDES:
        add(c.pose, f"{side}Arm", np.array([u(100, 200), 0, 0]), crouch, slice(a, b))


def _kick(c: ClipPlan, a: int, b: int, lead: int, last: bool) -> None:
    u, rng, t = c.rng.uniform, c.rng, c.hold(a, b)
    t0, T = lead / FPS + u(0.05, 0.2), t[-1]
    side = SIDES[int(rng.integers(2))]
    sgn, style = SIDE_SIGN[side], str(rng.choice(["front", "side", "back"], p=[0.55, 0.25, 0.2]))
    dk = min(u(0.6, 1.0), T - t0 - 0.6)
    A, yaw = c.planted[side]
    if style == "front":
        up, lat, fwd, pitch = u(0.3, 0.75), 0.0, u(0.4, 0.6), u(20, 45)
        add(c.pose, "Spine", np.array([-u(5, 15), 0, 0]), np.ones(b - a), slice(a, b))
    elif style == "side":
        up, lat, fwd, pitch = u(0.25, 0.5), sgn * u(0.3, 0.5), 0.1, u(0, 20)
    else:
        up, lat, fwd, pitch = u(0.2, 0.45), 0.0, -u(0.2, 0.4), u(10, 30)
    k = np.array([[0, 0, 0, 0, 0], [0.3, 0.3 * lat, 0.3, 0.15 * max(fwd, 0), 0.5 * pitch], [0.55, lat, up, fwd, pitch],
                  [0.8, 0.3 * lat, 0.3, 0.1 * max(fwd, 0), 0.5 * pitch], [1, 0, 0, 0, 0]])  # fmt: skip
    c.swing(Swing(side, c.t[a] + t0 + 0.3, c.t[a] + t0 + 0.3 + dk, A, yaw, "keys", keys=k))
    env = bump(t, t0, t0 + 0.3, t0 + 0.3 + dk, t0 + 0.6 + dk)
    c.offset_m[a:b, 0] -= sgn * u(0.05, 0.08) * env  # weight over the standing foot
    if style == "side":
        add(c.pose, "Spine", np.array([0, 0, sgn * u(10, 20)]), env, slice(a, b))
    elif style == "back":
        add(c.pose, "Spine", np.array([u(10, 25), 0, 0]), env, slice(a, b))
    for s in SIDES:  # arms out for balance
        blend(c.pose, f"{s}Arm", np.array([u(-40, 0), 0, u(30, 60)]), 0.7 * env, slice(a, b))


def _idle(c: ClipPlan, a: int, b: int, lead: int, last: bool) -> None:
    u, t = c.rng.uniform, c.hold(a, b)
    w = _envelope(t, 0, t[-1], min(0.5, t[-1] / 3 + 1e-3), last)
    sway = np.sin(2 * np.pi * t / u(2, 4) + u(0, 6.3))
    c.offset_m[a:b, 0] += u(0.01, 0.04) * sway * w
    c.roll_deg[a:b] += u(1, 3) * sway * w


# activity -> the function that plans it (the gaits are planned by ``locomote``)
ACTIVITIES = {"idle": _idle, "squat": _squat, "sit": _sit, "bend": _bend, "lunge": _lunge, "jump": _jump, "kick": _kick}


def program(rng: np.random.Generator, frames: int) -> list[tuple[str, float, float]]:
    """Activities (kind, start s, end s) filling ``frames`` frames."""
    total, t = frames / FPS, 0.0
    out: list[tuple[str, float, float]] = []
    while total - t > 1e-6:
        left = total - t
        moving = bool(out) and out[-1][0] in GAITS  # one locomotion at a time: it ends standing
        ok = [k for k, odds in KINDS.items() if odds.shortest_s <= left and not (moving and k in GAITS)] or ["idle"]
        p = np.array([KINDS[k].probability for k in ok])
        kind = ok[int(rng.choice(len(ok), p=p / p.sum()))]
        lo, hi = KINDS[kind].shortest_s, KINDS[kind].longest_s
        dur = rng.uniform(min(lo, left), min(hi, left))
        dur = left if left - dur < 0.8 else dur
        out.append((kind, t, t + dur))
        t += dur
    return out
