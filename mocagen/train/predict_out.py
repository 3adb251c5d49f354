"""What ``mocagen predict`` writes: NAME-K.json, NAME-K.obj (trimesh) and NAME-overlay.png
(left: the input with the predicted bodies' parts over it; right: the bodies' meshes
shaded over it). Every file goes through ``mocagen.files`` (atomic)."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np

from mocagen.files import write_atomic
from mocagen.geometry.projection import crop_affine
from mocagen.train.predict import Prediction, Predictor, to_image_px


def part_colours() -> np.ndarray:
    """(25, 3) uint8 BGR: background black, parts 1..24 spread over the hue circle."""
    hsv = np.zeros((25, 1, 3), np.uint8)
    hsv[1:, 0, 0] = (np.arange(24) * 180 // 24).astype(np.uint8)
    hsv[1:, 0, 1:] = 255
    return cv2.cvtColor(hsv, cv2.COLOR_HSV2BGR)[:, 0]


def iuv_picture(iuv: np.ndarray) -> np.ndarray:
    """(H, W, 3) IUV -> a BGR picture of its parts, shaded by V (what an overlay shows without a photo)."""
    img = part_colours()[iuv[..., 0]].astype(np.float32)
    img *= (0.55 + 0.45 * iuv[..., 2:3] / 255.0)
    return img.astype(np.uint8)


def write_mesh(path: Path, vertices: np.ndarray, faces: np.ndarray) -> None:
    """vertices (V, 3) metres, faces (F, 3) -> OBJ through trimesh."""
    import trimesh

    mesh = trimesh.Trimesh(vertices=vertices, faces=faces, process=False)
    blob = mesh.export(file_type=path.suffix.lstrip("."))
    write_atomic(path, blob if isinstance(blob, (bytes, str)) else json.dumps(blob))


def shade_mesh(canvas: np.ndarray, verts_px: np.ndarray, depth: np.ndarray, normals_z: np.ndarray, faces: np.ndarray,
               colour: tuple[int, int, int]) -> None:  # fmt: skip
    """Painter's algorithm: faces far to near, Lambert shade from the camera, in place."""
    tri = verts_px[faces]
    order = np.argsort(-depth[faces].mean(1))
    shade = np.clip(-normals_z, 0.15, 1.0)
    pts = np.round(tri * 4).astype(np.int32)  # 2 fractional bits
    base = np.array(colour, np.float64)
    for f in order:
        cv2.fillConvexPoly(canvas, pts[f], (base * shade[f]).tolist(), lineType=cv2.LINE_8, shift=2)


def face_normals_z(v: np.ndarray, faces: np.ndarray) -> np.ndarray:
    n = np.cross(v[faces[:, 1]] - v[faces[:, 0]], v[faces[:, 2]] - v[faces[:, 0]])
    return n[:, 2] / np.maximum(np.linalg.norm(n, axis=1), 1e-12)


def overlay(pr: Predictor, pred: Prediction, base: np.ndarray) -> np.ndarray:
    """(H, 2 W, 3) uint8 BGR: parts over ``base`` | shaded meshes over ``base``."""
    import torch as _torch

    H, W = base.shape[:2]
    left, right = base.copy(), (base * 0.6).astype(np.uint8)
    faces = np.asarray(pr.template.faces, np.int64)
    S = pr.crop_size
    with _torch.no_grad():
        cams = _torch.as_tensor(np.array([r["camera"]["weak_perspective"] for r in pred.records]), dtype=_torch.float32)
        labels = pr.hard.hard(_torch.as_tensor(pred.vertices, dtype=_torch.float32), cams)["I"].cpu().numpy()
    colours = part_colours()
    for b, rec in enumerate(pred.records):
        big = cv2.resize(labels[b].astype(np.uint8), (S, S), interpolation=cv2.INTER_NEAREST)
        M = cv2.invertAffineTransform(crop_affine(pred.boxes[b], S))
        back = cv2.warpAffine(big, M, (W, H), flags=cv2.INTER_NEAREST, borderValue=0)
        m = back > 0
        left[m] = (0.45 * left[m] + 0.55 * colours[back[m].astype(np.intp)]).astype(np.uint8)
        cam = np.asarray(rec["camera"]["weak_perspective"])
        v = pred.vertices[b]
        px = to_image_px(cam[0] * v[:, :2] + cam[1:], pred.boxes[b], S)
        hue = colours[1 + (7 * b) % 24].tolist()
        shade_mesh(right, px, v[:, 2], face_normals_z(v, faces), faces, (hue[0], hue[1], hue[2]))
    return np.concatenate([left, right], axis=1)


def write_prediction(pr: Predictor, pred: Prediction, out_dir: Path, base: np.ndarray | None, mesh_ext: str = "obj") -> list[Path]:
    """NAME-K.json, NAME-K.obj per person and NAME-overlay.png per image (NAME), each with
    that image's people only; the paths written."""
    out_dir.mkdir(parents=True, exist_ok=True)
    files: list[Path] = []
    faces = np.asarray(pr.template.faces, np.int64)
    for b, rec in enumerate(pred.records):
        stem = f"{rec['image']}-{rec['person']}"
        files.append(out_dir / f"{stem}.json")
        write_atomic(files[-1], json.dumps(rec, indent=1))
        files.append(out_dir / f"{stem}.{mesh_ext}")
        write_mesh(files[-1], pred.vertices[b], faces)
    images: dict[str, list[int]] = {}  # a results JSON may hold the people of several images
    for b, rec in enumerate(pred.records):
        images.setdefault(rec["image"], []).append(b)
    for image, idx in images.items():
        one = replace(pred, records=[pred.records[b] for b in idx], vertices=pred.vertices[idx], crops=pred.crops[idx],
                      boxes=pred.boxes[idx], people=[pred.people[b] for b in idx])  # fmt: skip
        pic = iuv_picture(np.max(np.stack([q.iuv for q in one.people]), axis=0)) if base is None else base
        files.append(out_dir / f"{image}-overlay.png")
        _, buf = cv2.imencode(".png", overlay(pr, one, pic))
        write_atomic(files[-1], buf.tobytes())
    return files
