"""Reading the `anny` body model (MakeHuman-based, CC0 assets) into plain numpy arrays
in mocagen's frame and on mocagen's 58 joints. Only ``mocagen template build`` and
``mocagen shapes sample`` use this module (extra ``template``: anny + torch).

anny's frame is Z up, facing -Y, person's left +X; mocagen's is Y up, facing +Z,
left +X, so ``ours = (x, z, -y)`` (a proper rotation about X).
"""

from __future__ import annotations

import contextlib
import ctypes
import io
import logging
import os
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np

from mocagen.body.skeleton import JOINT_INDEX, NUM_JOINTS
from mocagen.errors import require

log = logging.getLogger(__name__)

# anny -> mocagen axes, as a matrix acting on column vectors.
ANNY_TO_OURS = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])

_FINGER_BONES = {"thumb": 1, "index": 2, "middle": 3, "ring": 4, "pinky": 5}
_TOES = [f"toe{t}-{k}" for t in range(1, 6) for k in range(1, 4) if not (t == 1 and k == 3)]


def _groups() -> dict[str, tuple[str, ...]]:
    """Our joint -> the anny bones whose skin weights it takes. The first bone's head is
    the joint's position, except where JOINT_POSITION_RULES says otherwise. Bones left out
    of the 58 (twist bones, metacarpals, extra toe joints, pelvis.L/R, shoulder01, eyes)
    are merged into the nearest kept ancestor; all toes go to the toe-base joint ``foot``."""
    g: dict[str, tuple[str, ...]] = {
        "root": (),
        "pelvis": ("root", "pelvis.L", "pelvis.R"),
        "spine1": ("spine05",), "spine2": ("spine04",), "spine3": ("spine03",),
        "spine4": ("spine02",), "spine5": ("spine01",),
        "neck": ("neck01",), "neck2": ("neck02",), "neck3": ("neck03",),
        "head": ("head", "eye.L", "eye.R"), "head_top": (),
    }  # fmt: skip
    for side, s in (("left", "L"), ("right", "R")):
        g[f"{side}_hip"] = (f"upperleg01.{s}", f"upperleg02.{s}")
        g[f"{side}_knee"] = (f"lowerleg01.{s}", f"lowerleg02.{s}")
        g[f"{side}_ankle"] = (f"foot.{s}",)
        g[f"{side}_foot"] = tuple(f"{t}.{s}" for t in _TOES)
        g[f"{side}_collar"] = (f"clavicle.{s}", f"shoulder01.{s}")
        g[f"{side}_shoulder"] = (f"upperarm01.{s}", f"upperarm02.{s}")
        g[f"{side}_elbow"] = (f"lowerarm01.{s}", f"lowerarm02.{s}")
        g[f"{side}_wrist"] = (f"wrist.{s}",) + tuple(f"metacarpal{k}.{s}" for k in range(1, 5))
        g[f"{side}_hand"] = (f"finger3-1.{s}",)
        for finger, n in _FINGER_BONES.items():
            for k in (1, 2, 3):
                name = f"{side}_{finger}{k}"
                if name in JOINT_INDEX:
                    g[name] = (f"finger{n}-{k}.{s}",)
    return g


BONE_GROUPS = _groups()


@dataclass
class AnnyArrays:
    """anny's linear model in our frame. V vertices, K blendshapes, J' = 104 bones."""

    template_vertices: np.ndarray  # (V, 3) float64
    blendshapes: np.ndarray  # (K, V*3) float32, flattened for one matmul per batch
    template_bone_heads: np.ndarray  # (J', 3)
    bone_head_blendshapes: np.ndarray  # (K, J'*3)
    faces: np.ndarray  # (F, 3) int64
    bone_labels: list[str]
    bone_parents: np.ndarray  # (J',)
    vertex_bone_weights: np.ndarray  # (V, 9)
    vertex_bone_indices: np.ndarray  # (V, 9)
    phenotype_labels: list[str]
    local_change_labels: list[str]
    model: Any  # the anny.Anny torch module, for coefficients and cross-checks


@contextlib.contextmanager
def _library_output() -> Iterator[None]:
    """What anny's Warp prints while the model is made (its banner on stdout from Python, a
    CUDA note on descriptor 2 from C): on stderr with ``--debug`` (debug logging), dropped
    otherwise; stdout never gets it."""
    debug = logging.getLogger().isEnabledFor(logging.DEBUG)
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):
            stream.flush()
    saved: list[tuple[int, int]] = []
    try:
        sink = os.open(os.devnull, os.O_WRONLY)
        for fd in (1, 2):
            saved.append((fd, os.dup(fd)))
        os.dup2(saved[1][1] if debug else sink, 1)
        if not debug:
            os.dup2(sink, 2)
        os.close(sink)
    except OSError:  # no real descriptors (a test runner): Python-level redirect only
        pass
    target = sys.stderr if debug else io.StringIO()
    try:
        with contextlib.redirect_stdout(target):
            yield
    finally:
        with contextlib.suppress(Exception):
            ctypes.CDLL(None).fflush(None)
        for fd, copy in saved:
            os.dup2(copy, fd)
            os.close(copy)


def load_anny() -> AnnyArrays:
    """Load anny with its 254 default local changes, converted to our frame."""
    anny = require("anny", "template", "deriving the body template")
    torch = require("torch", "template", "deriving the body template")
    import warnings

    with warnings.catch_warnings(), _library_output():
        warnings.simplefilter("ignore")
        model = anny.Anny(local_changes="default")
    with torch.no_grad():
        tv = model.template_vertices.double().numpy()
        bs = model.blendshapes.double().numpy()
        bh = model.template_bone_heads.double().numpy()
        bhb = model.bone_heads_blendshapes.double().numpy()
    V, K = tv.shape[0], bs.shape[0]
    return AnnyArrays(
        template_vertices=tv @ ANNY_TO_OURS.T,
        blendshapes=(bs @ ANNY_TO_OURS.T).reshape(K, V * 3).astype(np.float32),
        template_bone_heads=bh @ ANNY_TO_OURS.T,
        bone_head_blendshapes=(bhb @ ANNY_TO_OURS.T).reshape(K, -1),
        faces=model.get_triangular_faces().numpy().astype(np.int64),
        bone_labels=list(model.bone_labels),
        bone_parents=np.asarray(model.bone_parents, dtype=np.int64),
        vertex_bone_weights=model.vertex_bone_weights.double().numpy(),
        vertex_bone_indices=model.vertex_bone_indices.numpy().astype(np.int64),
        phenotype_labels=list(model.phenotype_labels),
        local_change_labels=list(model.local_change_labels),
        model=model,
    )


def blend_coefficients(a: AnnyArrays, phenotypes: np.ndarray, local_changes: np.ndarray) -> np.ndarray:
    """anny blendshape coefficients. phenotypes (N, 6) in [0, 1] in a.phenotype_labels order,
    local_changes (N, 254) in [-1, 1] -> (N, K) float64."""
    torch = require("torch", "template", "deriving the body template")
    m = a.model
    with torch.no_grad():
        ph = torch.as_tensor(phenotypes, dtype=m.dtype)
        lc = torch.as_tensor(local_changes, dtype=m.dtype)
        fa = torch.zeros(ph.shape[0], len(m.facial_action_labels), dtype=m.dtype)
        return m._get_phenotype_blendshape_coefficients(ph, lc, fa).numpy()


def rest_bodies(a: AnnyArrays, coeffs: np.ndarray, batch: int = 256) -> tuple[np.ndarray, np.ndarray]:
    """Rest vertices (N, V, 3) float32 and bone heads (N, J', 3) float64 of anny bodies."""
    V = a.template_vertices.shape[0]
    verts = np.empty((coeffs.shape[0], V, 3), np.float32)
    for s in range(0, coeffs.shape[0], batch):
        c = coeffs[s : s + batch].astype(np.float32)
        verts[s : s + batch] = (c @ a.blendshapes).reshape(-1, V, 3) + a.template_vertices.astype(np.float32)
    heads = a.template_bone_heads + (coeffs @ a.bone_head_blendshapes).reshape(coeffs.shape[0], -1, 3)
    return verts, heads


def merged_skin_weights(a: AnnyArrays) -> np.ndarray:
    """(V, 58) float64 skin weights: each anny bone's weight moved to its group's joint."""
    bone_to_joint = np.full(len(a.bone_labels), -1, dtype=np.int64)
    for joint, bones in BONE_GROUPS.items():
        for b in bones:
            bone_to_joint[a.bone_labels.index(b)] = JOINT_INDEX[joint]
    unmapped = [a.bone_labels[i] for i in np.flatnonzero(bone_to_joint < 0)]
    if unmapped:
        raise RuntimeError(f"anny bones not assigned to any of the 58 joints: {unmapped}")
    V = a.vertex_bone_weights.shape[0]
    W = np.zeros((V, NUM_JOINTS))
    np.add.at(W, (np.repeat(np.arange(V), a.vertex_bone_weights.shape[1]), bone_to_joint[a.vertex_bone_indices].ravel()),
              a.vertex_bone_weights.ravel())  # fmt: skip
    return W / W.sum(axis=1, keepdims=True)


def joint_positions(a: AnnyArrays, verts: np.ndarray, heads: np.ndarray) -> np.ndarray:
    """Our 58 rest joints (N, 58, 3) from anny bone heads: root = pelvis on y = 0,
    foot = mean of the five toe bases, head_top = highest head vertex of the mean body."""
    idx = {n: i for i, n in enumerate(a.bone_labels)}
    J = np.zeros((heads.shape[0], NUM_JOINTS, 3))
    for name, bones in BONE_GROUPS.items():
        if bones:
            J[:, JOINT_INDEX[name]] = heads[:, idx[bones[0]]]
    for side, s in (("left", "L"), ("right", "R")):
        J[:, JOINT_INDEX[f"{side}_foot"]] = heads[:, [idx[f"toe{t}-1.{s}"] for t in range(1, 6)]].mean(1)
    J[:, JOINT_INDEX["head_top"]] = verts[:, head_top_vertex(a), :]
    J[:, 0] = J[:, JOINT_INDEX["pelvis"]] * np.array([1.0, 0.0, 1.0])
    return J


def head_top_vertex(a: AnnyArrays) -> int:
    """The vertex at the top of the head (largest y) of anny's template body."""
    return int(np.argmax(a.template_vertices[:, 1]))



def anny_posed_vertices(a: AnnyArrays, coeffs: np.ndarray, world_rot: np.ndarray, pelvis_pos: np.ndarray) -> np.ndarray:
    """Pose one anny body with anny's own kinematics and skinning ('world-orient': each bone
    gets a world orientation, its head follows its parent), for cross-checks.

    Args:
        coeffs: (1, K) blendshape coefficients of the body.
        world_rot: (T, 58, 3, 3) world rotation of each of our joints (ours = G_j[:3, :3]);
            every anny bone takes the rotation of the joint it is merged into.
        pelvis_pos: (T, 3) world position of the pelvis (anny's root bone head), our frame.
    Returns:
        (T, V, 3) float64 skinned vertices in our frame.
    """
    torch = require("torch", "template", "cross-checking against anny")
    m = a.model
    C = ANNY_TO_OURS
    bone_joint = np.zeros(len(a.bone_labels), dtype=np.int64)
    for joint, bones in BONE_GROUPS.items():
        for b in bones:
            bone_joint[a.bone_labels.index(b)] = JOINT_INDEX[joint]
    with torch.no_grad():
        rest = m.get_rest_model(torch.as_tensor(coeffs, dtype=m.dtype))
        P = rest["rest_bone_poses"][0].numpy()  # (J', 4, 4) anny frame
        T = world_rot.shape[0]
        R_anny = C.T @ world_rot[:, bone_joint] @ C  # (T, J', 3, 3)
        D = np.zeros((T, len(a.bone_labels), 4, 4))
        D[..., :3, :3] = R_anny @ P[:, :3, :3]
        D[..., 3, 3] = 1.0
        D[:, 0, :3, 3] = pelvis_pos @ C  # ours -> anny: C^T x
        transforms, _ = m.get_bone_transforms(torch.as_tensor(D, dtype=m.dtype), rest["rest_bone_poses"].expand(T, -1, -1, -1),
                                              pose_parameterization="world-orient")  # fmt: skip
        verts = m.get_skinned_vertices(bone_transforms=transforms, rest_vertices=rest["rest_vertices"].expand(T, -1, -1))
    return verts.numpy() @ C.T
