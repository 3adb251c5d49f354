"""The shipped body population: a fixed set of bodies drawn once from anny.

Sampling a body from anny runs torch float kernels whose low bits depend on the CPU, so
``identities: {sample: N, seed: S}`` drawn live from anny would give other betas on
another machine. Instead a population of ``POPULATION_SIZE`` bodies was sampled once
(``mocagen shapes population``, needs the 'template' extra) and ships with mocagen;
``sample`` then draws N of them with a numpy Generator, which is exact everywhere.

File (``population-v1.npz``, ``np.load(allow_pickle=False)``): ``betas`` (N, 50) float32
on the shipped template's shape space, ``sex`` (N,) str, ``age_years``, ``stature_m``,
``mass_kg``, ``bmi`` (N,) float32 (measured on the projected body, the one rendered),
scalars ``shape_space_hash`` (shape_space_hash of the template it was drawn on: the bodies
stay valid for any template with that mean body and shape space, e.g. one whose charts were
rebuilt), ``template_hash`` (its content hash, for the record), ``seed``, ``format_version``.
"""

from __future__ import annotations

import hashlib
import logging
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from mocagen.errors import InputFileError, RecipeError
from mocagen.files import atomic_path

POPULATION_FORMAT_VERSION = 1
POPULATION_FILENAME = f"population-v{POPULATION_FORMAT_VERSION}.npz"
POPULATION_SIZE = 20_000
POPULATION_SEED = 20191027
_CHUNK = 1_000  # bodies sampled from anny at once (their vertices: 0.3 GB float64 a chunk)
_META = ("sex", "age_years", "stature_m", "mass_kg", "bmi")
_MAX_BYTES = 64 << 20

log = logging.getLogger(__name__)


def shape_space_hash(template: Any) -> str:
    """sha256 over what betas mean: the mean body, the shape directions and their scale."""
    h = hashlib.sha256()
    for name in ("vertices", "shape_dirs", "shape_std"):
        a = np.ascontiguousarray(getattr(template, name), np.float32)
        h.update(f"{name}{a.shape}".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def shipped_population_path() -> Path:
    """The population file inside the installed package (mocagen/data/)."""
    return Path(__file__).resolve().parent.parent / "data" / POPULATION_FILENAME


@lru_cache(maxsize=2)
def load_population(path: str | None = None) -> dict[str, Any]:
    """The population as a dict of arrays (see the module docstring); the shipped one by
    default. Raises InputFileError naming the file."""
    p = Path(path) if path else shipped_population_path()
    if not p.is_file():
        raise InputFileError(p, None, "the body population file", "no such file; reinstall mocagen")
    if p.stat().st_size > _MAX_BYTES:
        raise InputFileError(p, None, f"a population under {_MAX_BYTES >> 20} MiB", f"{p.stat().st_size} bytes")
    try:
        with np.load(p, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
    except Exception as exc:
        raise InputFileError(p, None, "a population .npz", f"unreadable ({exc})") from exc
    betas = data.get("betas")
    if betas is None or betas.ndim != 2 or betas.shape[1] != 50 or not np.isfinite(betas).all():
        raise InputFileError(p, "betas", "(N, 50) finite float32", None if betas is None else betas.shape)
    for k in _META:
        if k not in data or data[k].shape != (len(betas),):
            raise InputFileError(p, k, f"({len(betas)},) per body", None if k not in data else data[k].shape)
    data["template_hash"] = str(data.get("template_hash", ""))
    data["shape_space_hash"] = str(data.get("shape_space_hash", ""))
    return data


def fits_population(template: Any) -> bool:
    """Whether the shipped population's betas mean the same bodies on ``template``."""
    return bool(load_population()["shape_space_hash"] == shape_space_hash(template))


def draw_population(n: int, seed: int, template: Any, id_prefix: str = "id") -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]]:
    """N distinct bodies of the shipped population, drawn by ``np.random.default_rng(seed)``:
    ids (N,) str (``id0000`` ...), betas (N, 50) float32, meta (per-body arrays plus
    ``population_index``). Raises RecipeError when the population was drawn on another
    shape space than ``template``'s or holds fewer than N bodies."""
    pop = load_population()
    size = len(pop["betas"])
    if not fits_population(template):
        raise RecipeError(
            f"sources.identities.sample: the shipped population was drawn for template {pop['template_hash'][:12]}, "
            f"whose shape space template {template.content_hash[:12]} does not share; "
            "give a bank of your own ('mocagen shapes sample --anny')")
    if not 1 <= n <= size:
        raise RecipeError(f"sources.identities.sample: expected 1..{size} bodies (the shipped population), found {n}; "
                          "for more, give a bank made with 'mocagen shapes sample --anny'")  # fmt: skip
    index = np.random.default_rng(seed).choice(size, size=n, replace=False)
    width = max(4, len(str(n - 1)))
    ids = np.array([f"{id_prefix}{i:0{width}d}" for i in range(n)])
    meta = {k: pop[k][index] for k in _META} | {"population_index": index.astype(np.int64)}
    return ids, pop["betas"][index].astype(np.float32), meta


def derive_population(template: Any, out: str | Path, n: int = POPULATION_SIZE, seed: int = POPULATION_SEED) -> Path:
    """Sample ``n`` bodies from anny onto ``template`` and write the population file
    (needs the 'template' extra; about 90 s per 1,000 bodies on 2 cores). Chunk k is
    sampled with seed ``seed + k``."""
    from mocagen.sampling.identities import sample_identity_bank

    parts: dict[str, list[np.ndarray]] = {k: [] for k in ("betas", *_META)}
    for k, lo in enumerate(range(0, n, _CHUNK)):
        bank = sample_identity_bank(min(_CHUNK, n - lo), seed + k, template)
        parts["betas"].append(bank.betas.astype(np.float32))
        for name in _META:
            parts[name].append(bank.meta[name].astype(str if name == "sex" else np.float32))
        log.info("population: %d / %d bodies", lo + len(bank), n)
    arrays = {k: np.concatenate(v) for k, v in parts.items()}
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(out) as tmp, open(tmp, "wb") as fh:
        np.savez_compressed(fh, **arrays, template_hash=np.array(template.content_hash),  # type: ignore[arg-type]
                            shape_space_hash=np.array(shape_space_hash(template)), seed=np.array(seed),
                            format_version=np.array(POPULATION_FORMAT_VERSION))
    return out
