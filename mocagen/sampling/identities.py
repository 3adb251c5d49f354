"""Identity banks: body identities as 50 shape coefficients (betas) of the template.

File formats (docs/template.md, "Identity banks"):
- NPZ: ``ids`` (N,) str, ``betas`` (N, 50) float32, optional per-identity arrays
  (``sex``, ``stature_m``, ``mass_kg``, ``bmi``, ``age_years``, ``phenotypes`` (N, 6),
  ``local_changes`` (N, 254)) and a scalar ``template_hash``. Read with allow_pickle=False.
- CSV: header ``id,beta_0,...,beta_49`` then optional metadata columns (``sex``,
  ``stature_m``, ``mass_kg``, ``bmi``, ...), one identity a row.
"""

from __future__ import annotations

import csv
import io
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mocagen.errors import InputFileError
from mocagen.files import atomic_path, not_a_file, write_atomic

NUM_BETAS = 50
MAX_IDENTITIES = 5_000_000  # refuse banks a malformed file could make us allocate beyond
# Most identities a recipe may sample or draw ({sample: N} / {random: N}); MOCA uses 2,781.
MAX_RECIPE_IDENTITIES = 100_000
_NUMERIC_META = ("stature_m", "mass_kg", "bmi", "age_years")


@dataclass
class IdentityBank:
    """ids (N,) str; betas (N, 50) float32; meta: name -> (N, ...) array."""

    ids: np.ndarray
    betas: np.ndarray
    meta: dict[str, np.ndarray] = field(default_factory=dict)
    template_hash: str = ""
    source: str = ""

    def __len__(self) -> int:
        return int(self.ids.shape[0])

    def subset(self, index: np.ndarray) -> IdentityBank:
        return IdentityBank(self.ids[index], self.betas[index], {k: v[index] for k, v in self.meta.items()}, self.template_hash, self.source)


BETA_LIMIT = 100.0  # |beta| in standard deviations of the shape space; real bodies stay within about 5


def _validate(path: str, ids: np.ndarray, betas: np.ndarray, where: str) -> None:
    if betas.ndim != 2 or betas.shape[1] != NUM_BETAS:
        raise InputFileError(path, where, f"{NUM_BETAS} shape coefficients per identity", f"shape {betas.shape}")
    if len(ids) == 0:
        raise InputFileError(path, where, "at least one identity", "none")
    if betas.shape[0] != len(ids):
        raise InputFileError(path, where, f"one row of coefficients per id ({len(ids)})", f"{betas.shape[0]} rows")
    bad = np.flatnonzero(~np.isfinite(betas).all(axis=1))
    if bad.size:
        raise InputFileError(path, where, "finite coefficients", f"NaN/inf in identity '{ids[bad[0]]}' ({bad.size} rows)")
    far = np.flatnonzero((np.abs(betas) > BETA_LIMIT).any(axis=1))
    if far.size:
        raise InputFileError(path, where, f"coefficients within +-{BETA_LIMIT:g} (standard deviations of the shape space)",
                             f"{float(np.abs(betas[far[0]]).max()):.3g} in identity '{ids[far[0]]}' ({far.size} rows)")  # fmt: skip
    uniq, counts = np.unique(ids, return_counts=True)
    if (counts > 1).any():
        raise InputFileError(path, where, "unique ids", f"duplicate id '{uniq[counts > 1][0]}' ({int((counts > 1).sum())} duplicated)")


def _load_npz(path: str) -> IdentityBank:
    try:
        with np.load(path, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
    except Exception as exc:
        raise InputFileError(path, None, "an .npz identity bank", f"unreadable ({exc})") from exc
    for key in ("ids", "betas"):
        if key not in data:
            raise InputFileError(path, key, f"an array '{key}'", f"keys {sorted(data)}")
    ids = data.pop("ids").astype(str)
    raw = data.pop("betas")
    try:
        betas = raw.astype(np.float32)
    except (TypeError, ValueError) as exc:
        raise InputFileError(path, "betas", "numeric coefficients", f"an array of {raw.dtype} ({exc})") from None
    _validate(path, ids, betas, "betas")
    th = str(data.pop("template_hash", ""))
    meta = {k: v for k, v in data.items() if v.ndim >= 1 and v.shape[0] == len(ids)}
    return IdentityBank(ids, betas, meta, th, path)


def _load_csv(path: str) -> IdentityBank:
    size = os.path.getsize(path)
    if size > 4 << 30:
        raise InputFileError(path, None, "a CSV under 4 GiB", f"{size} bytes")
    try:
        return _read_csv(path)
    except UnicodeDecodeError as exc:
        raise InputFileError(path, None, "UTF-8 text", f"byte 0x{exc.object[exc.start]:02x} at offset {exc.start}") from None
    except csv.Error as exc:
        raise InputFileError(path, None, "a CSV identity bank", f"a field the CSV reader refuses ({exc})") from None


def _read_csv(path: str) -> IdentityBank:
    with open(path, newline="", encoding="utf-8") as fh:
        reader = csv.reader(fh)
        header = next(reader, None)
        if not header or header[0].strip().lower() != "id":
            raise InputFileError(path, 1, "a header starting 'id,beta_0,...'", header[:3] if header else "an empty file")
        header = [h.strip() for h in header]
        beta_cols = [i for i, h in enumerate(header) if h.startswith("beta_")]
        if len(beta_cols) != NUM_BETAS:
            raise InputFileError(path, 1, f"{NUM_BETAS} beta_k columns", f"{len(beta_cols)}")
        ids, rows, meta_rows = [], [], []
        meta_cols = [i for i in range(1, len(header)) if i not in beta_cols]
        for lineno, row in enumerate(reader, start=2):
            if not row or not "".join(row).strip():
                continue
            if len(row) != len(header):
                raise InputFileError(path, lineno, f"{len(header)} fields", f"{len(row)}")
            try:
                rows.append([float(row[i]) for i in beta_cols])
            except ValueError as exc:
                raise InputFileError(path, lineno, "numeric beta values", str(exc).split(": ")[-1]) from exc
            ids.append(row[0].strip())
            meta_rows.append([row[i] for i in meta_cols])
            if len(ids) > MAX_IDENTITIES:
                raise InputFileError(path, lineno, f"at most {MAX_IDENTITIES} identities", "more")
    ids_a, betas = np.array(ids, dtype=str), np.array(rows, dtype=np.float32).reshape(-1, NUM_BETAS)
    _validate(path, ids_a, betas, "betas")
    meta: dict[str, np.ndarray] = {}
    for k, col in enumerate(meta_cols):
        values = [r[k] for r in meta_rows]
        name = header[col]
        if name in _NUMERIC_META:
            try:
                meta[name] = np.array(values, dtype=np.float64)
            except ValueError as exc:
                raise InputFileError(path, name, "numbers", str(exc)) from exc
        else:
            meta[name] = np.array(values, dtype=str)
    return IdentityBank(ids_a, betas, meta, "", path)


_LOADERS = {".npz": _load_npz, ".csv": _load_csv}


def load_identity_bank(path: str | os.PathLike[str]) -> IdentityBank:
    """Read a bank (.npz or .csv). Raises InputFileError naming the file and the problem."""
    p = str(path)
    if not os.path.isfile(p):
        raise InputFileError(p, None, "an identity bank file", not_a_file(p))
    loader = _LOADERS.get(Path(p).suffix.lower())
    if loader is None:
        raise InputFileError(p, None, f"one of {sorted(_LOADERS)}", f"suffix '{Path(p).suffix}'")
    return loader(p)


def save_identity_bank(bank: IdentityBank, path: str | os.PathLike[str]) -> Path:
    """Write atomically as .npz or .csv (by suffix)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.suffix.lower() == ".csv":
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        flat = {k: v for k, v in bank.meta.items() if v.ndim == 1}
        w.writerow(["id"] + [f"beta_{k}" for k in range(NUM_BETAS)] + list(flat))
        for i, ident in enumerate(bank.ids):
            w.writerow([ident] + [f"{b:.7g}" for b in bank.betas[i]] + [str(v[i]) for v in flat.values()])
        return write_atomic(path, buf.getvalue())
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        np.savez(fh, ids=bank.ids.astype(str), betas=bank.betas.astype(np.float32),
                 template_hash=np.array(bank.template_hash), **bank.meta)  # type: ignore[arg-type]  # fmt: skip
    return path


def draw_identities(n: int, seed: int, template: Any, id_prefix: str = "id") -> IdentityBank:
    """``n`` identities drawn from the shipped population with ``np.random.default_rng(seed)``:
    numpy only, the same betas on every machine (mocagen.sampling.population)."""
    from mocagen.sampling.population import draw_population

    ids, betas, meta = draw_population(n, seed, template, id_prefix)
    return IdentityBank(ids, betas, meta, template.content_hash, f"population draw n={n} seed={seed}")


def sample_identity_bank(n: int, seed: int, template: Any, ages: str = "adult", id_prefix: str = "id") -> IdentityBank:
    """Sample ``n`` bodies from anny (population.sample_population) and project them onto
    the template's shape space. Stature, mass and BMI are measured on the projected body
    (the one that is rendered); sex, age, phenotypes and local changes are where it came from.
    Needs the 'template' extra (anny)."""
    from mocagen.body import anny_source, population
    from mocagen.body.derive import aligned_population
    from mocagen.body.shape_space import ShapeSpace

    a = anny_source.load_anny()
    scale = float(template.meta.get("options", {}).get("local_scale", 1.0))
    pop = population.sample_population(a, n, np.random.default_rng(seed), ages=ages, local_scale=scale)
    verts, _ = aligned_population(a, pop)
    pop.vertices = np.empty((0, 0, 3), np.float32)  # only the betas are kept (0.5 GB at 2,781)
    space = ShapeSpace(template.vertices, template.shape_dirs, template.shape_std)
    betas = space.project(verts, NUM_BETAS).astype(np.float32)
    del verts
    # measured in chunks: 2,781 reconstructed float64 bodies would be 0.9 GB at once
    parts = [population.body_measures(space.reconstruct(betas[lo : lo + 256]), template.faces)
             for lo in range(0, n, 256)]  # fmt: skip
    stature, mass = (np.concatenate([p[k] for p in parts]) for k in (0, 1))
    meta = {
        "sex": pop.sex.astype(str), "age_years": pop.age_years, "stature_m": stature, "mass_kg": mass,
        "bmi": mass / stature**2, "phenotypes": pop.phenotypes, "local_changes": pop.local_changes,
    }  # fmt: skip
    width = max(4, len(str(n - 1)))
    ids = np.array([f"{id_prefix}{i:0{width}d}" for i in range(n)])
    return IdentityBank(ids, betas, meta, template.content_hash, f"anny sample n={n} seed={seed} ages={ages}")
