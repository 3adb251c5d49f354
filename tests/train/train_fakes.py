"""Synthetic test data for the trainer: a small mirror-symmetric template (tubes around
the 58-joint skeleton, DensePose part labels, mirrored charts) and a tiny shard dataset
rendered from it with the trainer's own point rasterizer (so images and ground truth
agree exactly)."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import scipy.sparse as sp

from mocagen.body.skeleton import FLIP_PERMUTATION, JOINT_INDEX, JOINT_NAMES, PARENTS, SMPL24_INDEX
from mocagen.body.template import Template, _hash_arrays, _to_arrays

PART_FLIP = np.array([0, 1, 2, 4, 3, 6, 5, 8, 7, 10, 9, 12, 11, 14, 13, 16, 15, 18, 17, 20, 19, 22, 21, 24, 23])

_LEFT = {  # left-side rest joints (x > 0); right side is the mirror
    "hip": (0.09, 0.90, 0.0), "knee": (0.10, 0.50, 0.0), "ankle": (0.10, 0.08, 0.0),
    "foot": (0.10, 0.02, 0.14), "collar": (0.05, 1.45, 0.0), "shoulder": (0.19, 1.45, 0.0),
    "elbow": (0.45, 1.43, 0.0), "wrist": (0.70, 1.42, 0.0), "hand": (0.78, 1.42, 0.0),
}  # fmt: skip
_CENTRE = {
    "root": 0.0, "pelvis": 0.95, "spine1": 1.05, "spine2": 1.15, "spine3": 1.25, "spine4": 1.33,
    "spine5": 1.42, "neck": 1.50, "neck2": 1.54, "neck3": 1.58, "head": 1.62, "head_top": 1.82,
}  # fmt: skip
# (start joint, end joint, radius, parts (front, back) for the left side or centre, skinned joint)
_LIMBS = [
    ("left_hip", "left_knee", 0.075, (8, 10)), ("left_knee", "left_ankle", 0.055, (12, 14)),
    ("left_ankle", "left_foot", 0.045, (5, 5)), ("left_shoulder", "left_elbow", 0.055, (15, 17)),
    ("left_elbow", "left_wrist", 0.045, (19, 21)), ("left_wrist", "left_hand", 0.035, (4, 4)),
]  # fmt: skip


def rest_joints() -> np.ndarray:
    """(58, 3) float64 symmetric rest joints."""
    j = np.zeros((58, 3))
    for name, y in _CENTRE.items():
        j[JOINT_INDEX[name]] = (0.0, y, 0.0)
    for name, p in _LEFT.items():
        j[JOINT_INDEX[f"left_{name}"]] = p
        j[JOINT_INDEX[f"right_{name}"]] = (-p[0], p[1], p[2])
    for i, name in enumerate(JOINT_NAMES):  # fingers: small offsets beyond the hand
        if i >= 30:
            side = 1.0 if name.startswith("left") else -1.0
            k = (i - 30) % 14
            j[i] = (side * (0.80 + 0.01 * (k % 3)), 1.42, 0.01 * (k // 3 - 2))
    return j


def _tube(a: np.ndarray, b: np.ndarray, radius: float, nseg: int, nring: int, central: bool):
    """Open tube from a to b: vertices (nring*nseg, 3), faces, U=|phi|/pi, V=along, phi from +z."""
    d = b - a
    L = np.linalg.norm(d)
    d = d / L
    ref = np.array([0.0, 0.0, 1.0]) if abs(d[2]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e_front = ref - d * (ref @ d)
    e_front /= np.linalg.norm(e_front)
    e_side = np.cross(d, e_front)
    if central or e_side[0] < 0:
        e_side = -e_side if e_side[0] < 0 else e_side
    phi = (np.arange(nseg) + 0.5) * 2 * np.pi / nseg
    phi = np.where(phi > np.pi, phi - 2 * np.pi, phi)
    s = np.linspace(0.0, 1.0, nring)
    ring = np.cos(phi)[:, None] * e_front + np.sin(phi)[:, None] * e_side
    verts = a + s[:, None, None] * (b - a) + radius * ring[None]
    uv = np.stack(np.broadcast_arrays(np.abs(phi)[None] / np.pi, s[:, None]), -1)
    faces = []
    for r in range(nring - 1):
        for k in range(nseg):
            i0, i1 = r * nseg + k, r * nseg + (k + 1) % nseg
            j0, j1 = i0 + nseg, i1 + nseg
            faces += [(i0, i1, j1), (i0, j1, j0)]
    return verts.reshape(-1, 3), np.array(faces), uv.reshape(-1, 2), np.repeat(s, nseg), np.tile(phi, nring)


def synthetic_template(nseg: int = 16, nring: int = 8, seed: int = 0) -> Template:
    """A mirror-symmetric template. Vertex layout: [left/centre tubes..., mirrored right tubes..., 58 joint vertices]."""
    J = rest_joints()
    parts_v: list[np.ndarray] = []
    verts, faces, uvs, fparts, skin_a, skin_b, along = [], [], [], [], [], [], []
    n = 0
    specs = [("pelvis", "neck", 0.14, "torso"), ("neck", "head_top", 0.095, "head")] + [
        (a, b, r, p) for a, b, r, p in _LIMBS
    ]
    for a, b, r, parts in specs:
        central = parts in ("torso", "head")
        v, f, uv, s, phi = _tube(J[JOINT_INDEX[a]], J[JOINT_INDEX[b]], r, nseg, nring, central)
        cen = v[f].mean(1)
        if parts == "torso":
            fp = np.where(cen[:, 2] >= 0, 2, 1)
        elif parts == "head":
            fp = np.where(cen[:, 0] >= 0, 24, 23)
        else:
            # front/back of a limb: by the sign of phi at the face's first corner's ring position
            ph = phi[f].mean(1)
            fp = np.where(np.abs(ph) < np.pi / 2, parts[0], parts[1])
        verts.append(v), faces.append(f + n), uvs.append(uv), fparts.append(fp), along.append(s)
        skin_a.append(np.full(len(v), JOINT_INDEX[a])), skin_b.append(np.full(len(v), _child_joint(a, b)))
        parts_v.append(np.full(len(v), central))
        n += len(v)
    V_left = np.concatenate(verts)
    F_left = np.concatenate(faces)
    central_v = np.concatenate(parts_v)
    uv_left = np.concatenate(uvs)
    fp_left = np.concatenate(fparts)
    s_left = np.concatenate(along)
    ja, jb = np.concatenate(skin_a), np.concatenate(skin_b)
    # torso: skin each ring to the spine joint at or below its height
    spine = [JOINT_INDEX[k] for k in ("pelvis", "spine1", "spine2", "spine3", "spine4", "spine5", "neck")]
    for v in np.flatnonzero(central_v & (ja == JOINT_INDEX["pelvis"])):
        below = [j for j in spine if J[j, 1] <= V_left[v, 1] + 1e-9]
        ja[v] = jb[v] = below[-1]
    head_v = central_v & (ja == JOINT_INDEX["neck"])
    ja[head_v] = np.where(V_left[head_v, 1] > J[JOINT_INDEX["head"], 1], JOINT_INDEX["head"], JOINT_INDEX["neck"])
    jb[head_v] = ja[head_v]
    # 2. Mirror the left limbs onto the right (central tubes are their own mirror).
    lim = ~central_v
    idx_l = np.flatnonzero(lim)
    V_r = V_left[idx_l] * [-1, 1, 1]
    new_index = np.full(len(V_left), -1)
    new_index[idx_l] = len(V_left) + np.arange(len(idx_l))
    limb_faces = np.all(lim[F_left], axis=1)
    F_r = new_index[F_left[limb_faces]][:, ::-1]
    fp_r = PART_FLIP[fp_left[limb_faces]]
    V = np.concatenate([V_left, V_r, J])
    F = np.concatenate([F_left, F_r]).astype(np.int32)
    face_parts = np.concatenate([fp_left, fp_r]).astype(np.uint8)
    uv_all = np.concatenate([uv_left, uv_left[idx_l], np.zeros((58, 2))])
    corner_uv = uv_all[F].astype(np.float32)
    nv = len(V)
    ja_all = np.concatenate([ja, FLIP_PERMUTATION[ja[idx_l]], np.arange(58)])
    jb_all = np.concatenate([jb, FLIP_PERMUTATION[jb[idx_l]], np.arange(58)])
    s_all = np.concatenate([s_left, s_left[idx_l], np.zeros(58)])
    w_b = np.where(ja_all != jb_all, 0.5 * np.clip((s_all - 0.75) / 0.25, 0, 1), 0.0)
    skin_indices = np.stack([ja_all, jb_all], 1).astype(np.int32)
    skin_weights = np.stack([1 - w_b, w_b], 1).astype(np.float32)
    # 3. vertex_flip: tubes by mirroring position, joint vertices through the joint permutation.
    vertex_flip = _mirror_index(V, nv - 58)
    vertex_flip[nv - 58 :] = nv - 58 + FLIP_PERMUTATION
    # central tubes: the mirrored vertex of a central vertex is another central vertex
    jv = nv - 58 + np.arange(58)
    joint_regressor = sp.csr_matrix((np.ones(58), (np.arange(58), jv)), shape=(58, nv))
    lsp = ["right_ankle", "right_knee", "right_hip", "left_hip", "left_knee", "left_ankle", "right_wrist",
           "right_elbow", "right_shoulder", "left_shoulder", "left_elbow", "left_wrist", "neck", "head_top"]  # fmt: skip
    coco = ["head", "head", "head", "head", "head", "left_shoulder", "right_shoulder", "left_elbow", "right_elbow",
            "left_wrist", "right_wrist", "left_hip", "right_hip", "left_knee", "right_knee", "left_ankle", "right_ankle"]  # fmt: skip
    lsp_r = sp.csr_matrix((np.ones(14), (np.arange(14), jv[[JOINT_INDEX[k] for k in lsp]])), shape=(14, nv))
    coco_r = sp.csr_matrix((np.ones(17), (np.arange(17), jv[[JOINT_INDEX[k] for k in coco]])), shape=(17, nv))
    shape_dirs = _symmetric_shape_dirs(V, vertex_flip, seed)
    t = Template(
        vertices=V.astype(np.float32), faces=F, joint_names=JOINT_NAMES, parents=PARENTS.copy(),
        skin_indices=skin_indices, skin_weights=skin_weights, joint_regressor=joint_regressor,
        shape_dirs=shape_dirs, shape_std=np.full(50, 0.01, np.float32), face_parts=face_parts,
        corner_uv=corner_uv, lsp14_regressor=lsp_r, coco17_regressor=coco_r,
        joint_flip=FLIP_PERMUTATION.copy(), part_flip=PART_FLIP.copy(), vertex_flip=vertex_flip,
        smpl24_index=SMPL24_INDEX.copy(), meta={"synthetic": True},
    )  # fmt: skip
    # the hash save_template would record, so a saved and reloaded copy matches the shards
    return dataclasses.replace(t, content_hash=_hash_arrays(_to_arrays(t)))


def _child_joint(a: str, b: str) -> int:
    return JOINT_INDEX[b] if not b.endswith(("hand", "foot", "top")) else JOINT_INDEX[a]


def _mirror_index(V: np.ndarray, n_mesh: int) -> np.ndarray:
    from scipy.spatial import cKDTree

    mesh = V[:n_mesh]
    d, idx = cKDTree(mesh).query(mesh * [-1, 1, 1])
    assert d.max() < 1e-6, d.max()
    out = np.arange(len(V))
    out[:n_mesh] = idx
    return out


def _symmetric_shape_dirs(V: np.ndarray, vflip: np.ndarray, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    dirs = np.zeros((50, len(V), 3))
    dirs[0] = V * [0.0, 0.04, 0.0]  # height
    dirs[1] = (V - [0, V[:, 1].mean(), 0]) * [0.05, 0.0, 0.05]  # girth
    smooth = rng.normal(size=(48, 4, 3)) * 0.004
    basis = np.stack([np.ones(len(V)), V[:, 1], np.abs(V[:, 0]), V[:, 2]], 1)
    dirs[2:] = np.einsum("vk,bkc->bvc", basis, smooth)
    mirrored = dirs[:, vflip] * [-1, 1, 1]
    return (0.5 * (dirs + mirrored)).astype(np.float32)


# ---------------------------------------------------------------------------------------
# A tiny dataset rendered from a template with a numpy point z-buffer (numpy + h5py only).


def surface_points(template: Template, count: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Area-weighted samples: face index (M,), barycentrics (M, 3)."""
    rng = np.random.default_rng(seed)
    v = template.vertices[template.faces].astype(np.float64)
    area = 0.5 * np.linalg.norm(np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0]), axis=1)
    face = rng.choice(len(area), size=count, p=area / area.sum())
    r1, r2 = rng.random(count), rng.random(count)
    s = np.sqrt(r1)
    bary = np.stack([1 - s, s * (1 - r2), s * r2], 1)
    return face, bary


def rasterize(template: Template, verts_cam: np.ndarray, K: np.ndarray, size: int, face: np.ndarray, bary: np.ndarray):
    """Point z-buffer of one posed body in camera coordinates -> iuv, face_id, barycentric, depth."""
    p = np.einsum("mk,mkc->mc", bary, verts_cam[template.faces[face]])
    uvw = p @ K.T
    u, v = uvw[:, 0] / uvw[:, 2], uvw[:, 1] / uvw[:, 2]
    px, py = np.rint(u).astype(int), np.rint(v).astype(int)
    ok = (px >= 0) & (px < size) & (py >= 0) & (py < size) & (p[:, 2] > 0)
    pix = (py * size + px)[ok]
    order = np.lexsort((p[ok, 2], pix))
    first = np.unique(pix[order], return_index=True)[1]
    sel = np.flatnonzero(ok)[order[first]]
    pix = pix[order[first]]
    iuv = np.zeros((size * size, 3), np.uint8)
    fid = np.full(size * size, -1, np.int32)
    bc = np.zeros((size * size, 3), np.float16)
    depth = np.zeros(size * size, np.uint16)
    f = face[sel]
    uvs = np.einsum("mk,mkc->mc", bary[sel], template.corner_uv[f])
    iuv[pix, 0] = template.face_parts[f]
    iuv[pix, 1:] = np.clip(np.rint(uvs * 255), 0, 255)
    fid[pix], bc[pix], depth[pix] = f, bary[sel], np.rint(p[sel, 2] * 1000)
    return (iuv.reshape(size, size, 3), fid.reshape(size, size), bc.reshape(size, size, 3), depth.reshape(size, size))


def _camera(rng: np.random.Generator, size: int, dist: float = 12.0):
    """Camera looking at the body from the front at ``dist`` m, narrow field of view."""
    yaw = rng.uniform(-0.6, 0.6)
    c, s = np.cos(yaw), np.sin(yaw)
    Ry = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    flip = np.diag([-1.0, -1.0, 1.0])  # world (Y up, body faces +Z) -> OpenCV camera looking at it along -Z
    R = np.diag([1.0, -1.0, -1.0]) @ Ry
    del flip
    t = np.array([0.0, 0.9, dist]) + rng.normal(scale=0.05, size=3)
    f = size * 0.85 * dist / 2.0  # 2 m span over 85% of the image
    K = np.array([[f, 0, (size - 1) / 2], [0, f, (size - 1) / 2], [0, 0, 1.0]])
    return K, R, t


def fake_clip(template: Template, rng: np.random.Generator, frames: int, size: int, points, beta=None):
    """One clip's per-frame fields (schema v1) of a random small motion."""
    from mocagen.body.lbs import pose_body

    beta = rng.normal(size=50) * 0.8 if beta is None else beta
    base = rng.normal(scale=0.15, size=(58, 3))
    base[0] = [0.0, rng.uniform(-0.5, 0.5), 0.0]
    theta = base[None] + rng.normal(scale=0.08, size=(frames, 58, 3))
    trans = np.zeros((frames, 3))
    body = pose_body(template, theta, beta, trans)
    K, R, t = _camera(rng, size)
    out: dict[str, list] = {}
    for i in range(frames):
        vc = body.vertices[i].astype(np.float64) @ R.T + t
        jc = body.joints[i].astype(np.float64) @ R.T + t
        iuv, fid, bc, depth = rasterize(template, vc, K, size, *points)
        j2 = jc @ K.T
        j2 = j2[:, :2] / j2[:, 2:]
        X = jc - jc[1:2]  # pelvis-relative (schema v1)
        xn = 2 * j2 / size - 1
        A = np.stack([X[:, :2].ravel(), np.tile([1.0, 0.0], 58), np.tile([0.0, 1.0], 58)], 1)
        sol, *_ = np.linalg.lstsq(A, xn.ravel(), rcond=None)
        res = np.sqrt(np.mean((A @ sol - xn.ravel()) ** 2)) * size / 2
        lsp = template.lsp14_regressor @ vc
        coco = template.coco17_regressor @ vc

        def proj(p):
            q = p @ K.T
            return q[:, :2] / q[:, 2:]

        vals = dict(
            iuv=iuv, depth=depth, face_id=fid, barycentric=bc, pose=theta[i], shape=beta, root_translation=trans[i],
            joints3d_world=body.joints[i], joints3d_cam=jc, joints2d=j2, joints_vis=np.ones(58, np.uint8),
            lsp14_2d=proj(lsp), lsp14_3d=lsp, coco17_2d=proj(coco), coco17_3d=coco, K=K, R=R, t=t,
            weak_persp=sol, weak_persp_residual=res, crop_box=np.array([0, 0, size, size]),
            frame_index=i, source_fps=30.0,
        )  # fmt: skip
        for k, v in vals.items():
            out.setdefault(k, []).append(np.asarray(v))
    return {k: np.stack(v) for k, v in out.items()}


def write_fake_dataset(root: Path, template: Template, clips: dict[str, int], frames: int = 6, size: int = 64,
                       seed: int = 0, clips_per_shard: int = 2, channels=("iuv", "depth", "face_id")) -> Path:
    """Shards + manifest.json under ``root``: ``clips[split]`` clips of ``frames`` frames each."""
    from mocagen.shards.schema import SHARD_DIR, shard_name
    from mocagen.shards.writer import ShardWriter

    rng = np.random.default_rng(seed)
    points = surface_points(template, 30 * size * size, seed)
    entries = []
    seq = 0
    for split, count in clips.items():
        for sh in range((count + clips_per_shard - 1) // clips_per_shard):
            attrs = {"split": split, "shard_index": sh, "template_hash": template.content_hash, "recipe_hash": "fake",
                     "atlas_version": int(template.atlas_version)}
            w = ShardWriter(root / SHARD_DIR / shard_name(split, sh), size, size, channels, attrs=attrs)
            for _ in range(min(clips_per_shard, count - sh * clips_per_shard)):
                data = fake_clip(template, rng, frames, size, points)
                data["sequence_index"] = np.full(frames, seq, np.int32)
                data["identity_index"] = np.full(frames, seq + 100, np.int32)
                w.add_clip(data, seq, seq + 100, f"seq{seq:03d}", f"id{seq + 100:03d}")
                seq += 1
            info = w.close()
            entries.append({**info.__dict__, "split": split})
    (root / "manifest.json").write_text(json.dumps({"format": "mocagen-dataset", "schema_version": 1, "shards": entries}, indent=1))
    return root


def train_one_thread(cfg):
    """``mocagen.train.trainer.train(cfg)`` on one torch thread (steady on a shared 2-core CI
    machine), the thread count restored afterwards; returns the last checkpoint's path."""
    import torch

    from mocagen.train.trainer import train

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        return train(cfg)
    finally:
        torch.set_num_threads(threads)


# what every tiny checkpoint of the predict and evaluate tests shares: 64 px crops, the tiny backbone
TINY_RUN = {"data.input_res": 64, "data.render_res": 32, "model.backbone": "tiny", "render.radius": 1, "render.sigma": 0.5}


def train_tiny(dataset, template, out, settings):
    """``train_one_thread`` of a TINY_RUN config on ``dataset`` with ``template`` into ``out``,
    ``settings`` (dotted keys) on top; returns the last checkpoint's path."""
    from mocagen.train.config import load_config

    return train_one_thread(load_config(None, {"data.dataset": str(dataset), "data.template": str(template), **TINY_RUN,
                                               "output.dir": str(out), **settings}))  # fmt: skip
