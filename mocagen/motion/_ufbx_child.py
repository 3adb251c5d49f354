"""Child process that reads one FBX file with ufbx and writes plain arrays.

Usage: ``python -m mocagen.motion._ufbx_child IN.fbx OUT.npz [ORACLE_FRAMES]``, or run
as a script (``python .../_ufbx_child.py ...``, what the parent does: it then imports
only numpy and ufbx, not the mocagen package, ~0.2 s less per file)
(ORACLE_FRAMES: comma-separated frame indices or slices, e.g. ``0::4,-1``; negative
counts from the end, out of range is ignored; frames whose world matrices are also taken
from ``ufbx.evaluate_scene``, for tests).

Why a child process: the ufbx 0.0.5 Python binding parses and evaluates every
shared file exactly, but its element wrappers are under-referenced, so freeing the
scene, ``with scene:``, garbage collection of wrappers and interpreter exit can
segfault (and ``transform_to_matrix`` always does). A crash must never take the
build process down, so ufbx runs here: every wrapper touched is kept alive in
``_KEEP``, results go to an ``.npz`` of plain arrays (no pickle), and the process
leaves through ``os._exit`` without running any finalizer. The parent
(``mocagen.motion.fbx``) turns a crash, a timeout or an error line into an
InputFileError. Everything is evaluated in file units: ufbx's unit conversion adds
adjust-scales that break ``parent @ local`` composition.

Exit codes: 0 ok; 3 ufbx or content error (one ``MOCAGEN_UFBX_ERROR {json}`` line
on stderr); 4 ufbx not importable; 2 bad arguments.
"""

from __future__ import annotations

import json
import os
import sys
from typing import Any

if __name__ == "__main__" and sys.path and os.path.abspath(sys.path[0]) == os.path.dirname(os.path.abspath(__file__)):
    del sys.path[0]  # run as a script: keep sibling modules (bvh.py, units.py ...) from shadowing others

import numpy as np  # noqa: E402

_KEEP: list[Any] = []  # never freed: see the module docstring
ERROR_TAG = "MOCAGEN_UFBX_ERROR"
MAX_SAMPLES = 5_000_000  # frames x joints: bounds memory (~400 MB) and time (~30 s)
BONE = 5  # ufbx.ElementType.BONE


def _keep(obj: Any) -> Any:
    _KEEP.append(obj)
    return obj


class ContentError(Exception):
    """The file parsed but holds no usable skeleton animation."""


def _fail(kind: str, message: str, code: int = 3) -> None:
    sys.stderr.write(f"{ERROR_TAG} {json.dumps({'kind': kind, 'message': message})}\n")
    sys.stderr.flush()
    os._exit(code)


def _trs(tr: Any) -> tuple[list[float], list[float], list[float]]:
    """ufbx Transform (a NamedTuple of plain values, safe to drop) -> lists."""
    t, q, s = tr.translation, tr.rotation, tr.scale
    return [t.x, t.y, t.z], [q.x, q.y, q.z, q.w], [s.x, s.y, s.z]


def _skeleton(nodes: list[Any]) -> tuple[list[int], list[int], list[int]]:
    """Joint node indices (depth-first, parents first), their parent joint index,
    and the chain of non-joint ancestors of the skeleton root (top first)."""
    index = {n.element_id: i for i, n in enumerate(nodes)}
    parent = [-1] * len(nodes)
    children: list[list[int]] = [[] for _ in nodes]
    for i, n in enumerate(nodes):
        p = _keep(n.parent)
        if p is not None and p.element_id in index:
            parent[i] = index[p.element_id]
            children[parent[i]].append(i)
    bone = [n.attrib_type == BONE for n in nodes]
    roots = [i for i in range(len(nodes)) if bone[i] and (parent[i] < 0 or not bone[parent[i]])]
    if not roots:
        raise ContentError("no bone nodes (a skeleton) in the file")
    has_bone = list(bone)
    for i in sorted(range(len(nodes)), key=lambda k: -nodes[k].node_depth):
        if has_bone[i] and parent[i] >= 0:
            has_bone[parent[i]] = True

    def subtree(r: int) -> list[int]:
        out, stack = [], [r]
        while stack:
            i = stack.pop()
            out.append(i)
            stack.extend(reversed([c for c in children[i] if has_bone[c]]))
        return out

    joints = max((subtree(r) for r in roots), key=len)
    pos = {node: j for j, node in enumerate(joints)}
    jparents = [pos.get(parent[i], -1) for i in joints]
    ancestors: list[int] = []
    a = parent[joints[0]]
    while a >= 0:
        ancestors.insert(0, a)
        a = parent[a]
    return joints, jparents, ancestors


def _pick_stack(scene: Any) -> tuple[Any, list[dict[str, Any]]]:
    stacks = _keep(list(scene.anim_stacks))
    info = []
    for st in stacks:
        layers = _keep(list(st.layers))
        props = sum(len(_keep(layer.anim_props)) for layer in layers)
        info.append({"name": st.name, "begin": st.time_begin, "end": st.time_end, "animated_props": props})
    with_curves = [k for k, d in enumerate(info) if d["animated_props"] > 0]
    if not with_curves:
        raise ContentError(f"no animation stack with curves (stacks: {[d['name'] for d in info]})")
    best = max(with_curves, key=lambda k: (info[k]["animated_props"], info[k]["end"] - info[k]["begin"]))
    return stacks[best], info


def _evaluate(ufbx: Any, anim: Any, nodes: list[Any], times: np.ndarray) -> dict[str, np.ndarray]:
    t = np.empty((len(times), len(nodes), 3))
    q = np.empty((len(times), len(nodes), 4))
    s = np.empty((len(times), len(nodes), 3))
    for f, time in enumerate(times):
        for j, node in enumerate(nodes):
            t[f, j], q[f, j], s[f, j] = _trs(ufbx.evaluate_transform(anim, node, float(time)))
    return {"t": t, "q": q, "s": s}


def _matrix(m: Any) -> list[list[float]]:
    cols = [_keep(getattr(m, f"c{k}")) for k in range(4)]
    return [[c.x for c in cols], [c.y for c in cols], [c.z for c in cols], [0.0, 0.0, 0.0, 1.0]]


def _oracle(ufbx: Any, scene: Any, anim: Any, idx: list[int], times: np.ndarray, frames: list[int]) -> np.ndarray:
    out = np.empty((len(frames), len(idx), 4, 4))
    for k, f in enumerate(frames):
        ev = _keep(ufbx.evaluate_scene(scene, anim, float(times[f])))
        ev_nodes = _keep(list(ev.nodes))
        out[k] = [_matrix(_keep(ev_nodes[i].node_to_world)) for i in idx]
    return out


def _frame_list(spec: str, num_frames: int) -> list[int]:
    """'0,5,-1' or slices '0::4,-1' (Python slice syntax over range(num_frames))."""
    frames: set[int] = set()
    for item in filter(None, spec.split(",")):
        if ":" in item:
            parts = [int(p) if p else None for p in item.split(":")]
            frames.update(range(num_frames)[slice(*parts)])
        elif -num_frames <= int(item) < num_frames:
            frames.add(int(item) % num_frames)
    return sorted(frames)


def extract(ufbx: Any, scene: Any, oracle_frames: str) -> dict[str, np.ndarray]:
    """All arrays the parent needs; quaternions are (x, y, z, w), lengths file units."""
    nodes = _keep(list(scene.nodes))
    joints, jparents, ancestors = _skeleton(nodes)
    stack, stacks_info = _pick_stack(scene)
    anim = _keep(stack.anim)
    settings = _keep(scene.settings)
    fps = float(settings.frames_per_second)
    span = float(stack.time_end - stack.time_begin)
    if not (np.isfinite(fps) and fps > 0 and np.isfinite(span) and span >= 0):
        raise ContentError(f"frame rate {fps} and stack length {span} s")
    num_frames = int(round(span * fps)) + 1
    jn = [nodes[i] for i in joints]
    if num_frames * len(jn) > MAX_SAMPLES:
        raise ContentError(f"{num_frames} frames x {len(jn)} joints (more than {MAX_SAMPLES:,} samples; "
                           f"stack '{stack.name}' lasts {span:g} s at {fps:g} fps)")  # fmt: skip
    times = stack.time_begin + np.arange(num_frames) / fps
    an = [nodes[i] for i in ancestors]
    rest = [_trs(_keep(n.local_transform)) for n in jn]
    anc_rest = [_trs(_keep(n.local_transform)) for n in an] or [([0.0] * 3, [0, 0, 0, 1.0], [1.0] * 3)]
    anim_j = _evaluate(ufbx, anim, jn, times)
    anim_a = _evaluate(ufbx, anim, an, times) if an else None
    axes = _keep(settings.axes)
    info = {
        "unit_meters": float(settings.unit_meters),
        "fps": fps,
        "stack": stack.name,
        "stacks": stacks_info,
        "time_begin": float(stack.time_begin),
        "up": int(axes.up),
        "ancestors": [n.name for n in an],
        "meshes": len(_keep(scene.meshes)),
        "skin_deformers": len(_keep(scene.skin_deformers)),
    }
    out = {
        "names": np.array([n.name for n in jn], dtype=str),
        "parents": np.array(jparents, dtype=np.int64),
        "rest_t": np.array([r[0] for r in rest]),
        "rest_q": np.array([r[1] for r in rest]),
        "rest_s": np.array([r[2] for r in rest]),
        "anc_rest_t": np.array([r[0] for r in anc_rest]),
        "anc_rest_q": np.array([r[1] for r in anc_rest]),
        "anc_rest_s": np.array([r[2] for r in anc_rest]),
        "anim_t": anim_j["t"],
        "anim_q": anim_j["q"],
        "anim_s": anim_j["s"],
        "rotation_order": np.array([int(n.rotation_order) for n in jn], dtype=np.int64),
        "inherit_mode": np.array([int(n.inherit_mode) for n in jn], dtype=np.int64),
        "info": np.array(json.dumps(info)),
    }
    if anim_a is not None:
        out.update({"anc_t": anim_a["t"], "anc_q": anim_a["q"], "anc_s": anim_a["s"]})
    frames = _frame_list(oracle_frames, num_frames)
    if frames:
        out["oracle_frames"] = np.array(frames, dtype=np.int64)
        out["oracle_world"] = _oracle(ufbx, scene, anim, joints, times, frames)
    return out


def main(argv: list[str]) -> None:
    if len(argv) not in (2, 3):
        _fail("usage", "usage: python -m mocagen.motion._ufbx_child IN.fbx OUT.npz [FRAMES]", 2)
    src, dst = argv[0], argv[1]
    oracle_frames = argv[2] if len(argv) == 3 else ""
    try:
        _frame_list(oracle_frames, 10)
    except (ValueError, TypeError):
        _fail("usage", f"bad oracle frame list {oracle_frames!r}", 2)
    try:
        import ufbx
    except ImportError as exc:
        _fail("import", f"cannot import ufbx: {exc}", 4)
    try:
        scene = _keep(ufbx.load_file(src))
        arrays = extract(ufbx, scene, oracle_frames)
    except ContentError as exc:
        _fail("content", str(exc))
    except Exception as exc:  # ufbx.UfbxError and anything the binding raises
        _fail(type(exc).__name__, str(exc))
    tmp = dst + ".incomplete.npz"
    np.savez(tmp, **arrays)  # type: ignore[arg-type]
    os.replace(tmp, dst)
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(0)


if __name__ == "__main__":
    main(sys.argv[1:])
