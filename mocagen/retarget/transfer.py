"""Rest-pose-aware transfer of a SourceClip onto the 58-joint template.

``retarget_clip(source, template, joint_map=None) -> RetargetedClip``. Steps:

1. Resample the source to 30 fps (slerp of local rotations, linear translations).
2. Source FK -> world rotations W (T, Js, 3, 3) and positions P (T, Js, 3); turn a
   Z-up source into Y-up.
3. Per mapped template joint j, a constant offset M_j (template rest frame in the
   source joint's local frame) from the clip itself, so any source rest pose works
   (T-pose, arms down, Bandai's degenerate zero pose): M_j u_j = the source bone in
   its local frame (primary, see plan.py) and M_j v_j ~ a twist reference (secondary,
   averaged over the clip). World rotation G_j(t) = W(t) M_j, then a swing makes the
   primary bone direction exact every frame.
4. Heading (yaw of the pelvis) and ground-plane translation go on ``root``; the rest of
   the pelvis rotation on ``pelvis``. The clip is turned to face +Z and moved to x = z = 0
   at frame 0. Translation is scaled by the leg-length ratio (template / source).
5. Height: the template's lowest foot point follows the source's lowest foot height
   (scaled) every frame, so the lowest contact of the clip is at y = 0 and no foot sinks;
   then a two-bone leg IK keeps every foot the source plants on the ground (contact.py).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mocagen.body.skeleton import JOINT_INDEX, JOINT_NAMES, NUM_JOINTS, PARENTS
from mocagen.errors import InputFileError
from mocagen.geometry.rotations import (
    axis_angle_to_matrix,
    matrix_to_axis_angle,
    matrix_to_quaternion,
    quaternion_to_matrix,
    slerp,
)
from mocagen.motion.clip import RetargetedClip, SourceClip, check_clip_length, resampled_frames
from mocagen.motion.kinematics import forward_kinematics as source_fk
from mocagen.retarget.contact import local_from_world, plant_feet
from mocagen.retarget.maps import JointMap, get_map
from mocagen.retarget.plan import RetargetPlan, make_plan
from mocagen.retarget.solve import heading, mean_rotation, swing, unit, wahba, yaw_matrix

TARGET_FPS = 30.0
_Z_UP_TO_Y_UP = np.array([[1.0, 0, 0], [0, 0, 1], [0, -1, 0]])  # ours = (x, z, -y)
_WEAK_HINGE = 0.1  # mean |sin(bend)| below which a hinge normal is too noisy to use
_FOOT_JOINTS = ("left_ankle", "left_foot", "right_ankle", "right_foot")
_HELD_UP_M = 0.03
_CONTACT_LIFT_M = 0.01  # a toe-less ankle this close to its lowest is planted
_ANKLE_PITCH_DEG = 60.0  # search range of a toe-less ankle's calibration
TRANSFER_VERSION = "3"


@dataclass
class Transfer:
    """Everything the checks need besides the clip (all at the output fps, our axes)."""

    clip: RetargetedClip
    plan: RetargetPlan
    source_positions: np.ndarray  # (T, Js, 3) source joints, turned to face +Z, source scale
    source_dirs: np.ndarray  # (T, B, 3) unit source direction each plan bone was matched to
    scale: float  # template leg length / source leg length
    rest_joints: np.ndarray  # (58, 3)
    source_foot_height: dict[str, np.ndarray]  # foot joint -> (T,) height above its clip minimum, metres (source)


def resample_source(clip: SourceClip, fps: float = TARGET_FPS) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Local rotations (T', J, 3, 3), root translation (T', 3), local translations or None at ``fps``."""
    T = clip.num_frames
    check_clip_length(clip.path, T, clip.fps)  # any reader: bounded before allocating
    n_out = resampled_frames(T, clip.fps, fps)
    if T == 1 or abs(clip.fps - fps) < 1e-9:
        return clip.rotations, clip.root_translation, clip.local_translations
    x = np.arange(n_out) * (clip.fps / fps)
    i0 = np.minimum(np.floor(x).astype(np.int64), T - 1)
    i1 = np.minimum(i0 + 1, T - 1)
    alpha = x - i0
    q = matrix_to_quaternion(clip.rotations)  # (T, J, 4)
    rot = quaternion_to_matrix(slerp(q[i0], q[i1], np.broadcast_to(alpha[:, None], (n_out, q.shape[1]))))

    def lerp(a: np.ndarray) -> np.ndarray:
        w = alpha.reshape((-1,) + (1,) * (a.ndim - 1))
        return a[i0] * (1 - w) + a[i1] * w

    local_t = None if clip.local_translations is None else lerp(clip.local_translations)
    return rot, lerp(clip.root_translation), local_t


def _source_world(clip: SourceClip) -> tuple[np.ndarray, np.ndarray]:
    rot, root, local_t = resample_source(clip)
    W, P = source_fk(clip.parents, rot, root, clip.offsets, local_t)
    if clip.up_axis.lower() == "z":
        W = _Z_UP_TO_Y_UP @ W
        P = P @ _Z_UP_TO_Y_UP.T
    if not (np.all(np.isfinite(W)) and np.all(np.isfinite(P))):
        raise InputFileError(clip.path, "motion", "finite joint rotations and positions", "NaN or infinity after FK")
    return W, P


def _vectors(P: np.ndarray, spec: tuple, t2s: dict[int, int]) -> np.ndarray:  # type: ignore[type-arg]
    """Source vector(s) of a plan spec over frames: (T, 3)."""
    if spec[0] == "hinge":
        a, b, c = (P[:, t2s[i]] for i in spec[1:])
        return np.cross(unit(b - a), unit(c - b))
    return P[:, t2s[spec[2]]] - P[:, t2s[spec[1]]]


def _template_vector(rest: np.ndarray, spec: tuple, joint: int) -> np.ndarray:  # type: ignore[type-arg]
    """Template-side twist reference of a plan spec in ``joint``'s rest frame (unit (3,)).

    Hinges: the normal (b - a) x (c - b) the limb shows when bent, i.e. knees bent 60 deg
    about +X (they flex backward; seen from the shin's frame the thigh turns instead) and
    elbows in their rest bend plane (anny's rest arm is bent ~47 deg; a straight arm flexes
    the forearm forward, +Z)."""
    if spec[0] != "hinge":
        return unit(rest[spec[2]] - rest[spec[1]])
    a, b, c = (rest[i] for i in spec[1:])
    upper, lower = unit(b - a), unit(c - b)
    if spec[1] in (JOINT_INDEX["left_hip"], JOINT_INDEX["right_hip"]):
        bend = axis_angle_to_matrix(np.array([np.pi / 3, 0, 0]))
        if joint == spec[1]:
            return unit(np.cross(upper, bend @ lower))
        return unit(np.cross(bend.T @ upper, lower))
    n = np.cross(upper, lower)
    return unit(n) if np.linalg.norm(n) > 0.2 else unit(np.cross(upper, np.array([0.0, 0, 1])))


def _local_mean(W: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, float]:
    """Mean over frames of world vectors v (T, 3) seen in frames W (T, 3, 3): (unit (3,), mean norm)."""
    loc = np.einsum("tba,tb->ta", W, v)
    m = loc.mean(axis=0)
    return unit(m), float(np.linalg.norm(m))


def _body_forward(P: np.ndarray, plan: RetargetPlan) -> np.ndarray:
    hips = plan.primary.get(JOINT_INDEX["pelvis"])
    if hips is None:
        return np.broadcast_to(np.array([0.0, 0, 1]), (len(P), 3))
    lateral = P[:, plan.t2s[hips[1]]] - P[:, plan.t2s[hips[0]]]
    return unit(np.cross(lateral, np.array([0.0, 1, 0])))


def _flat_foot_dir(W: np.ndarray, P: np.ndarray, plan: RetargetPlan, j: int, u_t: np.ndarray) -> np.ndarray | None:
    """Source-local direction the template's ankle->ball bone takes when the source foot
    is flat on the ground (both foot joints near their lowest), or None without such frames.

    The ankle and ball joints sit differently in each skeleton (flat Bandai feet pitch
    the bone 40 deg down, CMU 10-15, the template 23): matching the raw bone would put
    toes or heels through the floor."""
    a, b = plan.primary[j]
    ya, yb = P[:, plan.t2s[a], 1], P[:, plan.t2s[b], 1]
    legs = max(_leg_length(P, plan.t2s), 1e-6)
    for tol in (0.0125, 0.025, 0.05):  # fraction of leg length
        flat = np.flatnonzero((ya - ya.min() < tol * legs) & (yb - yb.min() < tol * legs))
        if flat.size:
            break
    else:
        return None
    d = P[flat, plan.t2s[b]] - P[flat, plan.t2s[a]]
    yaw = np.arctan2(d[:, 0], d[:, 2]) - np.arctan2(u_t[0], u_t[2])
    flat_t = np.einsum("tab,b->ta", yaw_matrix(yaw), u_t)
    return unit(np.einsum("tba,tb->a", W[flat, plan.t2s[j]], flat_t))


def _flat_ankle_offset(W: np.ndarray, P: np.ndarray, plan: RetargetPlan, rest: np.ndarray, j: int,
                       M0: np.ndarray) -> np.ndarray:  # fmt: skip
    """Offset of an ankle whose source has no toe joint (CMU Daz rig): M0 (the mean
    rotation relative to the knee) pitched about the template foot's lateral axis so the
    ball of the template foot touches the floor, never passes below it, on the clip's most
    constraining frame (a flat planted foot in a walk; ball height = the source ankle's
    height above its lowest, scaled, plus the template bone's drop below its rest drop).

    Without it the template foot keeps the source's mean ankle angle, which in a walk
    points the toes 4-15 deg below flat and puts the ball of the foot through the floor."""
    ball = JOINT_INDEX[JOINT_NAMES[j].replace("_ankle", "_foot")]
    bone = rest[ball] - rest[j]
    y = P[:, plan.t2s[j], 1]
    legs = max(_leg_length(P, plan.t2s), 1e-6)
    lift = (y - y.min()) * (_leg_length(rest[None]) / legs)  # (T,) template ankle above its lowest
    pitch = np.radians(np.arange(-_ANKLE_PITCH_DEG, _ANKLE_PITCH_DEG + 0.01, 0.25))  # (G,) + lifts the toes
    c, s = np.cos(-pitch), np.sin(-pitch)  # rotation about +X lowers a +Z bone for positive angles
    R = np.zeros((len(pitch), 3, 3))
    R[:, 0, 0], R[:, 1, 1], R[:, 1, 2], R[:, 2, 1], R[:, 2, 2] = 1, c, -s, s, c
    drop = np.einsum("tb,gbc,c->tg", (W[:, plan.t2s[j]] @ M0)[:, 1], R, bone)  # (T, G) ball - ankle height
    height = lift[:, None] + drop - bone[1]  # (T, G) ball height above the floor
    for frames in (lift >= 0, lift < _CONTACT_LIFT_M):  # every frame, else the planted ones (a rolled foot)
        clearance = height[frames].min(axis=0)  # (G,) lowest ball height
        ok = np.flatnonzero(clearance >= 0)
        if ok.size:
            return M0 @ R[int(ok[0])]
    return M0 @ R[int(np.argmax(clearance))]


def _offsets(W: np.ndarray, P: np.ndarray, plan: RetargetPlan, rest: np.ndarray) -> tuple[dict[int, np.ndarray], dict[int, np.ndarray]]:
    """Constant offset M_j (3, 3) of every mapped template joint (step 3), and for the
    ankles the calibration rotation (source-local) applied to the source foot bone."""
    M: dict[int, np.ndarray] = {}
    calib: dict[int, np.ndarray] = {}
    forward = _body_forward(P, plan)
    for j in sorted(plan.t2s):
        Wj = W[:, plan.t2s[j]]
        anc = int(PARENTS[j])
        while anc >= 0 and anc not in M:
            anc = int(PARENTS[anc])
        if anc >= 0:  # mean relative rotation to the mapped ancestor = identity
            M0 = mean_rotation(np.swapaxes(Wj, -1, -2) @ W[:, plan.t2s[anc]]) @ M[anc]
        else:
            M0 = Wj[0].T
        if j not in plan.primary:
            no_ball = JOINT_NAMES[j].endswith("_ankle") and JOINT_INDEX[JOINT_NAMES[j].replace("_ankle", "_foot")] not in plan.t2s
            M[j] = _flat_ankle_offset(W, P, plan, rest, j, M0) if no_ball else M0
            continue
        a, b = plan.primary[j]
        u_t = unit(rest[b] - rest[a])
        u_s, _ = _local_mean(Wj, P[:, plan.t2s[b]] - P[:, plan.t2s[a]])
        if JOINT_NAMES[j].endswith("_ankle") and JOINT_NAMES[b].endswith("_foot"):
            flat = _flat_foot_dir(W, P, plan, j, u_t)
            if flat is not None:
                calib[j] = swing(u_s, flat)
                u_s = flat
        spec = plan.secondary.get(j)
        if spec is None:
            M[j] = swing(M0 @ u_t, u_s) @ M0
            continue
        v_t = _template_vector(rest, spec, j)
        v_s, strength = _local_mean(Wj, _vectors(P, spec, plan.t2s))
        if spec[0] == "hinge" and strength < _WEAK_HINGE:
            v_t, (v_s, _) = np.array([0.0, 0, 1]), _local_mean(Wj, forward)
        M[j] = wahba(np.stack([u_t, v_t]), np.stack([u_s, v_s]), np.array([100.0, 1.0]))
    return M, calib


def _world_rotations(W: np.ndarray, P: np.ndarray, plan: RetargetPlan, rest: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Template world rotations (T, 58, 3, 3) (unmapped joints follow their parent) and
    the source direction (T, B, 3) each plan bone was matched to."""
    M, calib = _offsets(W, P, plan, rest)
    T = len(W)
    G = np.empty((T, NUM_JOINTS, 3, 3))
    G[:, 0] = np.eye(3)
    targets = {}
    for j in range(1, NUM_JOINTS):
        if j not in plan.t2s:
            G[:, j] = G[:, PARENTS[j]]
            continue
        Wj = W[:, plan.t2s[j]]
        Gj = Wj @ M[j]
        if j in plan.primary:
            a, b = plan.primary[j]
            target = P[:, plan.t2s[b]] - P[:, plan.t2s[a]]
            if j in calib:  # source-local calibration of the foot bone
                target = np.einsum("tab,bc,tdc,td->ta", Wj, calib[j], Wj, target)
            Gj = swing(Gj @ unit(rest[b] - rest[a]), target) @ Gj
            targets[j] = unit(target)
        G[:, j] = Gj
    dirs = np.stack([targets[j] for j in sorted(plan.primary)], axis=1) if targets else np.zeros((T, 0, 3))
    return G, dirs


def _leg_length(pos: np.ndarray, index: dict[int, int] | None = None) -> float:
    """Mean over sides of hip-knee + knee-ankle lengths (median over frames) of pos (T, J, 3)."""
    total = []
    for side in ("left", "right"):
        ids = [JOINT_INDEX[f"{side}_{n}"] for n in ("hip", "knee", "ankle")]
        if index is not None:
            if not all(i in index for i in ids):
                continue
            ids = [index[i] for i in ids]
        seg = np.linalg.norm(np.diff(pos[:, ids], axis=1), axis=-1).sum(axis=1)
        total.append(float(np.median(seg)))
    return float(np.mean(total)) if total else 0.0


def _canonicalize(G: np.ndarray, P: np.ndarray, dirs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Turn so the pelvis faces +Z at frame 0 (the origin shift happens in _root_translation)."""
    yaw0 = float(heading(G[0, JOINT_INDEX["pelvis"]]))
    H = yaw_matrix(np.array(-yaw0))
    return H @ G, P @ H.T, dirs @ H.T, yaw0


def _local_theta(G: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World rotations (T, 58, 3, 3) -> local rotation matrices, with yaw split onto root."""
    pelvis = JOINT_INDEX["pelvis"]
    G = G.copy()
    G[:, 0] = yaw_matrix(heading(G[:, pelvis]))
    return local_from_world(G), G


def _foot_heights(P: np.ndarray, plan: RetargetPlan) -> dict[str, np.ndarray]:
    """Source foot joint -> (T,) height above the lowest the joint gets in the clip, or its
    mirror twin when that is over _HELD_UP_M lower (a foot held up for the whole clip is
    then not 'on the ground'; CMU legs differ by ~1.7 cm, so small differences are kept)."""
    lows: dict[str, float] = {}
    for name in _FOOT_JOINTS:
        if JOINT_INDEX[name] in plan.t2s:
            lows[name] = float(P[:, plan.t2s[JOINT_INDEX[name]], 1].min())
    out = {}
    for name, low in lows.items():
        twin = name.replace("left_", "right_") if name.startswith("left_") else name.replace("right_", "left_")
        ref = lows.get(twin, low) if low - lows.get(twin, low) > _HELD_UP_M else low
        out[name] = P[:, plan.t2s[JOINT_INDEX[name]], 1] - ref
    return out


def _root_translation(local: np.ndarray, P_src: np.ndarray, plan: RetargetPlan, rest: np.ndarray, scale: float,
                      parents: np.ndarray) -> np.ndarray:  # fmt: skip
    """(T, 3) root translation: scaled ground-plane path, height from foot tracking (step 5)."""
    from mocagen.body.lbs import forward_kinematics

    pelvis = JOINT_INDEX["pelvis"]
    path = P_src[:, plan.t2s[pelvis]] * scale
    trans = np.zeros((len(local), 3))
    trans[:, [0, 2]] = path[:, [0, 2]] - path[:1, [0, 2]]
    world = forward_kinematics(local, rest, parents, trans)
    src_h = _foot_heights(P_src, plan)
    if src_h:
        lowest_src = np.min(np.stack(list(src_h.values())), axis=0) * scale
        ids = [JOINT_INDEX[n] for n in src_h]
        lowest_tpl = np.min(world[:, ids, 1, 3] - rest[ids, 1], axis=1)
        trans[:, 1] = lowest_src - lowest_tpl
    else:  # no feet mapped: keep the scaled pelvis height over the source's lowest point
        trans[:, 1] = path[:, 1] - rest[pelvis, 1]
    return trans


def transfer(source: SourceClip, template, joint_map: JointMap | str | None = None) -> Transfer:  # type: ignore[no-untyped-def]
    """Retarget and keep the intermediate data (see :class:`Transfer`)."""
    jmap = get_map(joint_map, source.joint_names, source.path)
    t2s = jmap.resolve(source.joint_names)
    missing = [n for n in ("pelvis",) if JOINT_INDEX[n] not in t2s]
    if missing:
        raise InputFileError(source.path, "skeleton", f"the joint map '{jmap.name}' to find {missing}",
                             f"joints {source.joint_names[:20]}")  # fmt: skip
    rest = np.asarray(template.rest_joints(None), np.float64)
    parents = np.asarray(template.parents, np.int64)
    W, P = _source_world(source)
    plan = make_plan(t2s, source.parents, rest, P)
    G, dirs = _world_rotations(W, P, plan, rest)
    G, P, dirs, yaw0 = _canonicalize(G, P, dirs)
    local, G = _local_theta(G)
    src_leg = _leg_length(P, plan.t2s)
    tpl_leg = _leg_length(rest[None])
    scale = tpl_leg / src_leg if src_leg > 1e-6 else 1.0
    trans = _root_translation(local, P, plan, rest, scale, parents)
    G, trans = plant_feet(G, trans, rest, _foot_heights(P, plan), scale)
    local = local_from_world(G)
    coverage = np.zeros(NUM_JOINTS, dtype=bool)
    coverage[list(t2s)] = True
    coverage[0] = True
    clip = RetargetedClip(
        theta=matrix_to_axis_angle(local).astype(np.float32),
        root_translation=trans.astype(np.float32),
        fps=TARGET_FPS,
        coverage=coverage,
        source_path=str(source.path),
        source_sha256=source.sha256,
        source_fps=float(source.fps),
        joint_map=jmap.name,
        meta={"template_hash": getattr(template, "content_hash", ""), "map_digest": jmap.digest,
              "scale": scale, "source_heading_deg": float(np.degrees(yaw0)),
              "source_frames": source.num_frames, "transfer_version": TRANSFER_VERSION,
              "warnings": list(source.meta.get("warnings", []))},
    )  # fmt: skip
    return Transfer(clip, plan, P, dirs, scale, rest, _foot_heights(P, plan))


def retarget_clip(source: SourceClip, template, joint_map: JointMap | str | None = None) -> RetargetedClip:  # type: ignore[no-untyped-def]
    """Retarget ``source`` onto ``template`` (anything with ``rest_joints(None)`` (58, 3),
    ``parents`` (58,) and ``content_hash``). ``joint_map``: a JointMap, a built-in map
    name, a YAML path, or None to detect it from the joint names."""
    return transfer(source, template, joint_map).clip
