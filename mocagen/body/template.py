"""The body template file: one ``.npz`` holding everything needed to pose, skin and
rasterize a body. Loaded with numpy + scipy only (no torch, no anny).

Fields are documented in docs/template.md ("Template file"). Shapes use V vertices,
F faces, J = 58 joints, B = 50 shape coefficients.
"""

from __future__ import annotations

import hashlib
import json
import os
import zipfile
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
import scipy.sparse as sp

from mocagen.errors import TemplateError
from mocagen.files import atomic_path, json_loads

FORMAT_VERSION = 2  # 2: DensePose's chart layout (atlas version 2) and its uv_flip table
READABLE_VERSIONS = (1, 2)  # format 1 holds the atlas of version 1 (V along every part)
TEMPLATE_FILENAME = f"template-v{FORMAT_VERSION}.npz"

# name -> (dtype, shape with symbolic dims) of every dense array in the file.
_ARRAYS: dict[str, tuple[str, tuple[str | int, ...]]] = {
    "vertices": ("float32", ("V", 3)),
    "faces": ("int32", ("F", 3)),
    "parents": ("int64", (58,)),
    "skin_indices": ("int32", ("V", "K")),
    "skin_weights": ("float32", ("V", "K")),
    "shape_dirs": ("float32", ("B", "V", 3)),
    "shape_std": ("float32", ("B",)),
    "face_parts": ("uint8", ("F",)),
    "corner_uv": ("float32", ("F", 3, 2)),
    "joint_flip": ("int64", (58,)),
    "part_flip": ("int64", (25,)),
    "vertex_flip": ("int64", ("V",)),
    "smpl24_index": ("int64", (24,)),
}
# Format 2 adds these (format 1 files get the version-1 flip table and atlas version 1).
_ARRAYS_V2: dict[str, tuple[str, tuple[str | int, ...]]] = {"uv_flip": ("float32", (25, 2, 3)), "atlas_version": ("int64", ())}
# name -> number of rows of every sparse (rows x V) regressor, stored as CSR triplets.
_REGRESSORS: dict[str, int] = {"joint_regressor": 58, "lsp14_regressor": 14, "coco17_regressor": 17}
# Files a hostile or damaged template could use to make us allocate: refuse beyond these.
_MAX_VERTICES = 200_000
_MAX_MEMBER_BYTES = 2 << 30


# The template that ships with mocagen (mocagen/data/), derived once by ``mocagen template
# build``: the derivation runs anny's torch/warp float kernels, whose low bits differ between
# CPUs, so every machine uses these bytes rather than its own derivation.
SHIPPED_TEMPLATE_HASH = "712b3f5d69470be717b0befaaed22705ee2563427779084c98b00c1039e4f830"
SHIPPED_TEMPLATE_SHA256 = "be27af1aa30def4d991296c6db3d16a3a56c636c37bcc288336dca79bde2fda0"


def cache_dir() -> Path:
    """``$MOCAGEN_CACHE`` or ``~/.cache/mocagen``."""
    return Path(os.environ.get("MOCAGEN_CACHE") or Path.home() / ".cache" / "mocagen")


def shipped_template_path() -> Path:
    """The template file inside the installed package."""
    return Path(__file__).resolve().parent.parent / "data" / TEMPLATE_FILENAME


def default_template_path() -> Path:
    """The template every stage uses unless a recipe names its own: the shipped one."""
    return shipped_template_path()


def derived_template_path() -> Path:
    """Where ``mocagen template build`` writes a re-derived template: the cache."""
    return cache_dir() / TEMPLATE_FILENAME


@dataclass(frozen=True, eq=False)
class Template:
    """A loaded body template.

    Attributes:
        vertices: (V, 3) float32 rest vertices of the mean body, metres, Y up, facing +Z,
            feet on y = 0, pelvis above the origin. Rest pose as anny's (A-pose).
        faces: (F, 3) int32 triangles, counter-clockwise seen from outside.
        joint_names: 58 names (mocagen.body.skeleton.JOINT_NAMES).
        parents: (58,) int64, -1 for the root.
        skin_indices, skin_weights: (V, K) int32 / float32 top-K linear blend skinning
            weights; each row sums to 1.
        joint_regressor: (58, V) sparse: rest joints = joint_regressor @ rest vertices.
        shape_dirs: (50, V, 3) float32 PCA directions scaled by their standard deviation,
            so a body is ``vertices + einsum('b,bvc->vc', beta, shape_dirs)`` with beta ~ N(0, 1).
        shape_std: (50,) float32 standard deviation (metres, RMS per coordinate scale)
            of each principal component before scaling.
        face_parts: (F,) uint8 DensePose part 1..24 of each face.
        corner_uv: (F, 3, 2) float32 (U, V) in [0, 1] of each face corner in its part's chart.
        lsp14_regressor, coco17_regressor: (14, V), (17, V) sparse keypoint regressors over
            posed vertices.
        joint_flip: (58,) joint permutation for a horizontal mirror.
        part_flip: (25,) part label permutation for a horizontal mirror (index 0 = background).
        vertex_flip: (V,) the mirror image vertex of each vertex.
        smpl24_index: (24,) our joint index of each SMPL-24 joint.
        uv_flip: (25, 2, 3) float32 per-part affine (U, V) map of a horizontal mirror
            (mocagen.body.atlas_layout.uv_flip_table; None: the version-1 table).
        atlas_version: chart layout of face_parts / corner_uv: 2 DensePose's, 1 the older
            one (V along every part); shards record it.
        meta: provenance and the figures measured when it was built (JSON-able dict).
        content_hash: sha256 over every array, identifies the template in shards and caches.
    """

    vertices: np.ndarray
    faces: np.ndarray
    joint_names: tuple[str, ...]
    parents: np.ndarray
    skin_indices: np.ndarray
    skin_weights: np.ndarray
    joint_regressor: sp.csr_matrix
    shape_dirs: np.ndarray
    shape_std: np.ndarray
    face_parts: np.ndarray
    corner_uv: np.ndarray
    lsp14_regressor: sp.csr_matrix
    coco17_regressor: sp.csr_matrix
    joint_flip: np.ndarray
    part_flip: np.ndarray
    vertex_flip: np.ndarray
    smpl24_index: np.ndarray
    meta: dict[str, Any] = field(default_factory=dict)
    content_hash: str = ""
    uv_flip: np.ndarray = None  # type: ignore[assignment]  # None -> the version-1 table (__post_init__)
    atlas_version: int = 2

    def __post_init__(self) -> None:
        if self.uv_flip is None:
            from mocagen.body.atlas_layout import v1_uv_flip

            object.__setattr__(self, "uv_flip", v1_uv_flip().astype(np.float32))

    @property
    def num_vertices(self) -> int:
        return int(self.vertices.shape[0])

    @property
    def num_betas(self) -> int:
        return int(self.shape_dirs.shape[0])

    @cached_property
    def joint_template(self) -> np.ndarray:
        """(58, 3) float64 rest joints of the mean body."""
        return np.asarray(self.joint_regressor @ self.vertices.astype(np.float64))

    @cached_property
    def joint_shape_dirs(self) -> np.ndarray:
        """(50, 58, 3) float64 rest joint offsets per unit beta."""
        dirs = self.shape_dirs.astype(np.float64)
        return np.stack([np.asarray(self.joint_regressor @ d) for d in dirs])

    @cached_property
    def skin_matrix(self) -> sp.csr_matrix:
        """(V, 58) sparse linear blend skinning weights."""
        V, K = self.skin_indices.shape
        rows = np.repeat(np.arange(V), K)
        m = sp.csr_matrix(
            (self.skin_weights.ravel().astype(np.float64), (rows, self.skin_indices.ravel())),
            shape=(V, len(self.parents)),
        )
        m.eliminate_zeros()  # top-K storage pads rows with zero weights
        return m

    def shaped_vertices(self, beta: np.ndarray | None) -> np.ndarray:
        """Rest vertices of body ``beta`` (up to 50,) -> (V, 3) float32."""
        if beta is None:
            return self.vertices
        beta = np.asarray(beta, dtype=np.float32)
        n = beta.shape[0]
        # einsum streams the (n, V*3) block once; BLAS gemv was 4x slower here.
        flat = np.einsum("b,bk->k", beta, self.shape_dirs[:n].reshape(n, -1))
        return self.vertices + flat.reshape(-1, 3)

    def rest_joints(self, beta: np.ndarray | None) -> np.ndarray:
        """Rest joints of body ``beta`` -> (58, 3) float64."""
        if beta is None:
            return self.joint_template
        beta = np.asarray(beta, dtype=np.float64)
        return self.joint_template + np.tensordot(beta, self.joint_shape_dirs[: beta.shape[0]], axes=1)


def _hash_arrays(arrays: dict[str, np.ndarray]) -> str:
    h = hashlib.sha256()
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        h.update(name.encode())
        h.update(str(a.dtype).encode())
        h.update(str(a.shape).encode())
        h.update(a.tobytes())
    return h.hexdigest()


def _to_arrays(t: Template) -> dict[str, np.ndarray]:
    arrays: dict[str, np.ndarray] = {name: np.asarray(getattr(t, name)).astype(dt) for name, (dt, _) in _ARRAYS.items()}
    if t.atlas_version >= 2:  # format 1 files hash without them, as they were written
        arrays["uv_flip"] = np.asarray(t.uv_flip, np.float32)
        arrays["atlas_version"] = np.array(t.atlas_version, np.int64)
    arrays["joint_names"] = np.array(t.joint_names)
    for name in _REGRESSORS:
        m = sp.csr_matrix(getattr(t, name))
        arrays[f"{name}.data"] = m.data.astype(np.float32)
        arrays[f"{name}.indices"] = m.indices.astype(np.int32)
        arrays[f"{name}.indptr"] = m.indptr.astype(np.int64)
    return arrays


def template_hash(t: Template) -> str:
    """The content hash ``save_template`` records for ``t`` (sha256 over every array)."""
    return _hash_arrays(_to_arrays(t))


def save_template(t: Template, path: str | os.PathLike[str]) -> str:
    """Write ``t`` atomically to ``path`` (.npz, format 2; a template of atlas version 1 is
    written as format 1); returns its content hash."""
    arrays = _to_arrays(t)
    digest = _hash_arrays(arrays)
    arrays["format_version"] = np.array(FORMAT_VERSION if t.atlas_version >= 2 else 1)
    arrays["content_hash"] = np.array(digest)
    arrays["meta_json"] = np.array(json.dumps(t.meta, sort_keys=True))
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        np.savez_compressed(fh, **arrays)  # type: ignore[arg-type]
    return digest


def load_template(path: str | os.PathLike[str] | None = None, verify: bool = False) -> Template:
    """Load a template file (default: the cached one, see ``mocagen template build``).

    Raises TemplateError naming the file and what is wrong; ``verify`` recomputes the hash.
    """
    path = Path(path) if path is not None else default_template_path()
    if not path.exists():
        raise TemplateError(
            f"{path}: no body template here; reinstall mocagen (it ships one), or derive one with "
            "'mocagen template build' (needs: pip install 'mocagen[template]')"
        )
    try:
        with zipfile.ZipFile(path) as zf:
            for info in zf.infolist():
                if info.file_size > _MAX_MEMBER_BYTES:
                    raise TemplateError(f"{path}: member {info.filename} declares {info.file_size} bytes")
        with np.load(path, allow_pickle=False) as npz:
            raw = {k: npz[k] for k in npz.files}
    except TemplateError:
        raise
    except Exception as exc:  # zipfile.BadZipFile, ValueError, OSError, ...
        raise TemplateError(f"{path}: not a readable template .npz ({exc})") from exc
    version = int(raw.get("format_version", -1))
    if version not in READABLE_VERSIONS:
        raise TemplateError(f"{path}: format_version {version}, this mocagen reads {list(READABLE_VERSIONS)}; rebuild it")
    fields = {**_ARRAYS, **(_ARRAYS_V2 if version >= 2 else {})}
    missing = [k for k in fields if k not in raw] + [f"{k}.data" for k in _REGRESSORS if f"{k}.data" not in raw]
    if missing:
        raise TemplateError(f"{path}: missing fields {missing}")
    n_vert = int(raw["vertices"].shape[0])
    if not 0 < n_vert <= _MAX_VERTICES:
        raise TemplateError(f"{path}: vertices: expected 1..{_MAX_VERTICES} rows, found {n_vert}")
    kw: dict[str, Any] = {k: raw[k] for k in fields}
    kw["atlas_version"] = int(raw["atlas_version"]) if version >= 2 else 1
    kw["joint_names"] = tuple(str(s) for s in raw["joint_names"])
    for name, rows in _REGRESSORS.items():
        kw[name] = sp.csr_matrix(
            (raw[f"{name}.data"], raw[f"{name}.indices"], raw[f"{name}.indptr"]), shape=(rows, n_vert)
        )
    kw["meta"] = json_loads(str(raw.get("meta_json", "{}")))
    kw["content_hash"] = str(raw["content_hash"])
    t = Template(**kw)
    _check_shapes(t, path)
    if verify and _hash_arrays(_to_arrays(t)) != t.content_hash:
        raise TemplateError(f"{path}: content hash mismatch; the file is damaged, rebuild it")
    return t


def _check_shapes(t: Template, path: Path) -> None:
    dims = {"V": t.vertices.shape[0], "F": t.faces.shape[0], "K": t.skin_indices.shape[1], "B": t.shape_dirs.shape[0]}
    for name, (_, shape) in {**_ARRAYS, **_ARRAYS_V2}.items():
        want = tuple(dims[d] if isinstance(d, str) else d for d in shape)
        got = np.asarray(getattr(t, name)).shape
        if got != want:
            raise TemplateError(f"{path}: {name}: expected shape {want}, found {got}")
    if len(t.joint_names) != 58:
        raise TemplateError(f"{path}: joint_names: expected 58, found {len(t.joint_names)}")
    if t.faces.size and (t.faces.min() < 0 or t.faces.max() >= dims["V"]):
        raise TemplateError(f"{path}: faces index outside 0..{dims['V'] - 1}")

