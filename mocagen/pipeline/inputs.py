"""Resolve a recipe's inputs: motion files (globs, a manifest, built-in synthesized
clips) with their sha256 and sequence ids, and the identity bank (ids + betas).

Motion manifest (``manifests/*.json``)::

    {"format": "mocagen-motion-manifest", "version": 1,
     "root": "builtin:synth" | "DIR (relative to the manifest's folder or absolute)",
     "files": [{"path": "walk_00.bvh", "sha256": "...", "licence": "CC0"}, ...]}
"""

from __future__ import annotations

import glob
import hashlib
import itertools
import json
import logging
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mocagen.body.template import Template, cache_dir, load_template
from mocagen.errors import InputFileError, RecipeError
from mocagen.files import json_loads, sha256_file, write_atomic
from mocagen.recipe.schema import Recipe
from mocagen.sampling.identities import (
    IdentityBank,
    draw_identities,
    load_identity_bank,
    sample_identity_bank,
    save_identity_bank,
)
from mocagen.sampling.population import fits_population
from mocagen.sampling.split import derive_rng

BUILTIN_SYNTH = "builtin:synth"
MAX_GENERATED_CLIPS = 100_000  # builtin:synth:N: 40 times MOCA's 2,446 sequences
MANIFEST_FORMAT = "mocagen-motion-manifest"
MOTION_SUFFIXES = (".bvh", ".fbx", ".npz")
NUM_BETAS = 50
_MAX_MANIFEST_BYTES = 64 << 20


@dataclass(frozen=True)
class MotionInput:
    """One motion file: ``id`` (resolve_motions: what the recipe names it, posix), ``path``
    (absolute), ``expected_sha256`` (from a manifest, or None)."""

    id: str
    path: str
    expected_sha256: str | None = None


@dataclass(frozen=True)
class IdentityInput:
    """ids: N identity ids; betas: (N, 50) float32; meta: per-identity arrays / info."""

    ids: list[str]
    betas: np.ndarray
    source: str
    meta: dict[str, Any]


def synth_motions(out_dir: Path) -> Path:
    """Write the built-in procedural clips (``mocagen motions synth``) into ``out_dir``."""
    # imported here: the motion generators load scipy.spatial (0.2 s)
    from mocagen.motion.synth import write_synth_clips

    out_dir.mkdir(parents=True, exist_ok=True)
    if not any(out_dir.glob("*.bvh")):
        write_synth_clips(out_dir)
    return out_dir


def generated_motions(spec: str, origin: str) -> tuple[int, list[Path]]:
    """``builtin:synth:N[:SEED]``: SEED (default 0) and clips 0 .. N-1 of generated motion
    set SEED, written on first use into ``$MOCAGEN_CACHE/synth/v<generator version>-seed<SEED>/``."""
    from mocagen.motion.synth import GENERATOR_VERSION, write_generated

    parts = spec.split(":")[2:]
    try:
        count, seed = int(parts[0]), int(parts[1]) if len(parts) == 2 else 0
    except (ValueError, IndexError):
        count, seed = 0, 0
    if not 1 <= count <= MAX_GENERATED_CLIPS or not 0 <= seed < 2**63 or len(parts) > 2:
        raise RecipeError(f"{origin}: sources.motions: expected 'builtin:synth:N' or 'builtin:synth:N:SEED' "
                          f"with N in 1..{MAX_GENERATED_CLIPS} and SEED >= 0, found {spec!r}")  # fmt: skip
    folder = cache_dir() / "synth" / f"v{GENERATOR_VERSION}-seed{seed}"
    return seed, write_generated(folder, count, seed, workers=os.cpu_count() or 1, skip_existing=True)


def resolve_input_path(recipe: Recipe, path: str) -> Path:
    """A recipe's input path: as given (absolute, ~, or relative to the working directory),
    else relative to the recipe's folder, else to its parent (a repository's recipes/)."""
    p = Path(os.path.expanduser(path))
    if p.is_absolute() or p.exists() or recipe.source_path.startswith("<"):
        return p
    here = Path(recipe.source_path).resolve().parent
    for base in (here, here.parent):
        if (base / p).exists():
            return base / p
    return p


def resolve_motions(recipe: Recipe, out_dir: Path) -> list[MotionInput]:
    """All motion inputs of a recipe, sorted by id. Raises RecipeError when nothing matches.

    Sequence ids come from what the recipe names, never from where files live: a glob's
    files are named by their path relative to the glob's fixed folder (or to
    ``sources.motion_root``), built-in clips as ``builtin:synth/NAME`` and generated ones as
    ``builtin:synth:SEED/NAME``. Where two files get one id, both ids carry the file's
    sha256 (``ID@sha256:0123456789ab``). Ids, and so the split, stay the same when the
    cache, the working directory or the data folder moves."""
    src = recipe.sources
    origin = recipe.source_path
    if src.motion_manifest:
        return _read_motion_manifest(resolve_input_path(recipe, src.motion_manifest), out_dir, origin)
    root = Path(os.path.expanduser(src.motion_root)).resolve() if src.motion_root else None
    named: list[tuple[str, Path]] = []
    for pattern in (corpus_glob(p, src.corpus_root) for p in src.optional_motions):
        matched = _glob_motions(pattern)
        if not matched:
            logging.getLogger(__name__).info("%s: sources.optional_motions: nothing matches %r", origin, pattern)
        named += _named_by_glob(matched, root or _glob_root(pattern), origin)
    required = list(src.motions)
    if not named and src.fallback_motions:
        logging.getLogger(__name__).warning("%s: no motion corpus found (sources.optional_motions); using "
                                            "sources.fallback_motions %s", origin, list(src.fallback_motions))  # fmt: skip
        required += src.fallback_motions
    for pattern in (corpus_glob(p, src.corpus_root) for p in required):
        if pattern == BUILTIN_SYNTH:
            named += [(f"{BUILTIN_SYNTH}/{p.name}", p) for p in sorted(synth_motions(out_dir / "inputs" / "motions").glob("*.bvh"))]
            continue
        if pattern.startswith(BUILTIN_SYNTH + ":"):
            seed, files = generated_motions(pattern, origin)
            named += [(f"{BUILTIN_SYNTH}:{seed}/{p.name}", p) for p in files]
            continue
        matched = _glob_motions(pattern)
        if not matched:
            raise RecipeError(f"{origin}: sources.motions: expected files matching {pattern!r} "
                              f"(suffix {', '.join(MOTION_SUFFIXES)}), found none; point it at your files with "
                              "--set sources.motions='/data/mixamo/**/*.fbx'")
        named += _named_by_glob(matched, root or _glob_root(pattern), origin)
    return _unique_ids(named)


def _named_by_glob(files: list[Path], root: Path, origin: str) -> list[tuple[str, Path]]:
    out = []
    for p in sorted({f.resolve() for f in files}):
        if not p.is_relative_to(root):
            raise RecipeError(f"{origin}: sources.motion_root: expected a folder holding every motion file, "
                              f"found {str(root)!r}, which does not hold {str(p)!r} (leave it out to name files by their glob)")
        out.append((p.relative_to(root).as_posix(), p))
    return out


def _glob_root(pattern: str) -> Path:
    """The fixed folder of a glob: its leading components without a wildcard
    (``../data/mixamo/**/*.fbx`` -> ``../data/mixamo``), resolved."""
    parts = Path(os.path.expanduser(pattern)).parts
    fixed = list(itertools.takewhile(lambda c: not glob.has_magic(c), parts[:-1]))
    return Path(*fixed).resolve() if fixed else Path.cwd().resolve()


def _unique_ids(named: list[tuple[str, Path]]) -> list[MotionInput]:
    """One input per file (the first name a file got), ids made unique by sha256; sorted by id."""
    by_path: dict[Path, str] = {}
    for ident, p in named:
        by_path.setdefault(p.resolve(), ident)
    count: dict[str, int] = {}
    for ident in by_path.values():
        count[ident] = count.get(ident, 0) + 1
    out = [MotionInput(id=ident if count[ident] == 1 else f"{ident}@sha256:{sha256_file(p)[:12]}", path=str(p))
           for p, ident in by_path.items()]  # fmt: skip
    return sorted(out, key=lambda m: m.id)


def corpus_glob(pattern: str, corpus_root: str | None) -> str:
    """``pattern`` with ``{corpus_root}`` replaced by the recipe's sources.corpus_root."""
    return pattern.replace("{corpus_root}", corpus_root) if corpus_root else pattern


def _glob_motions(pattern: str) -> list[Path]:
    matched = [Path(p) for p in glob.glob(os.path.expanduser(pattern), recursive=True)]
    return [p for p in matched if p.is_file() and p.suffix.lower() in MOTION_SUFFIXES]


def _read_motion_manifest(path: Path, out_dir: Path, origin: str) -> list[MotionInput]:
    if not path.is_file():
        raise RecipeError(f"{origin}: sources.motion_manifest: expected an existing file, found {str(path)!r}")
    if path.stat().st_size > _MAX_MANIFEST_BYTES:
        raise InputFileError(path, None, "a manifest under 64 MiB", f"{path.stat().st_size} bytes")
    try:
        data = json_loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise InputFileError(path, None, "JSON", f"invalid JSON ({exc})") from exc
    if not isinstance(data, dict) or data.get("format") != MANIFEST_FORMAT:
        raise InputFileError(path, "format", repr(MANIFEST_FORMAT), repr(data.get("format") if isinstance(data, dict) else data))
    root_text = str(data.get("root", "."))
    root = synth_motions(out_dir / "inputs" / "motions") if root_text == BUILTIN_SYNTH else (path.parent / root_text)
    entries = data.get("files")
    if not isinstance(entries, list):
        raise InputFileError(path, "files", "a list of {path, sha256}", type(entries).__name__)
    out = []
    for i, e in enumerate(entries):
        if not isinstance(e, dict) or not isinstance(e.get("path"), str):
            raise InputFileError(path, f"files[{i}]", "{path: str, sha256: str}", e)
        out.append(MotionInput(id=e["path"], path=str((root / e["path"]).resolve()), expected_sha256=e.get("sha256")))
    return sorted(out, key=lambda m: m.id)


def write_motion_manifest(path: Path, motions: list[MotionInput], root: str, licence: str = "") -> None:
    """Write a motion manifest listing ``motions`` with their current sha256."""
    files = [{"path": m.id, "sha256": sha256_file(m.path), **({"licence": licence} if licence else {})} for m in motions]
    doc = {"format": MANIFEST_FORMAT, "version": 1, "root": root, "files": files}
    write_atomic(path, json.dumps(doc, indent=1) + "\n")


def resolve_identities(recipe: Recipe, template: Template | None = None, out_dir: Path | None = None,
                       write_cache: bool = True) -> IdentityInput:
    """The identity bank of a recipe: a bank file, sampled with anny (cached in
    ``OUT/inputs/``; read, not written, with ``write_cache=False``), or N(0, 1) betas."""
    ident = recipe.sources.identities
    if ident.random is not None:
        if ident.random < 1:
            raise RecipeError(f"{recipe.source_path}: sources.identities.random: expected an int >= 1, found {ident.random}")
        betas = derive_rng(ident.seed, "identities-random").standard_normal((ident.random, NUM_BETAS)).astype(np.float32)
        ids = [f"random{ident.seed}-{i:05d}" for i in range(ident.random)]
        return IdentityInput(ids, betas, f"random:{ident.random}:{ident.seed}", {})
    if ident.sample is not None:
        if ident.sample < 1:
            raise RecipeError(f"{recipe.source_path}: sources.identities.sample: expected an int >= 1, found {ident.sample}")
        bank = _sampled_bank(ident.sample, ident.seed, template, out_dir, write_cache)
        source = f"sample:{ident.sample}:{ident.seed}"
    elif str(ident.path).lower().endswith(".json"):
        return _identity_spec(recipe, resolve_input_path(recipe, str(ident.path)), template, out_dir, write_cache)
    else:
        assert ident.path is not None  # guaranteed by recipe validation
        bank_path = resolve_input_path(recipe, ident.path)
        if not bank_path.is_file():
            raise RecipeError(f"{recipe.source_path}: sources.identities: expected an identity bank file, found no file {ident.path!r}")
        bank = load_identity_bank(bank_path)
        source = f"file:{ident.path}"
    betas = np.asarray(bank.betas, np.float32)
    if betas.ndim != 2 or betas.shape[1] > NUM_BETAS:
        raise InputFileError(ident.path or source, "betas", f"(N, <= {NUM_BETAS})", betas.shape)
    if betas.shape[1] < NUM_BETAS:
        betas = np.pad(betas, ((0, 0), (0, NUM_BETAS - betas.shape[1])))
    meta = dict(bank.meta)
    return IdentityInput([str(i) for i in bank.ids], betas, source, meta)


IDENTITY_SPEC_FORMAT = "mocagen-identity-spec"


def _identity_spec(recipe: Recipe, path: Path, template: Template | None, out_dir: Path | None,
                   write_cache: bool = True) -> IdentityInput:
    """An identity-bank specification (manifests/*_identities.json): ``{"format":
    "mocagen-identity-spec", "version": 1, "sample": N, "seed": S, "template_hash": H,
    "betas_sha256": X}``. Sampled like ``{sample: N, seed: S}``; with template H the betas'
    sha256 is compared with X and a difference logged (anny or torch versions differ)."""
    import logging

    if not path.is_file():
        raise RecipeError(f"{recipe.source_path}: sources.identities: expected an identity spec file, found no file {str(path)!r}")
    try:
        spec = json_loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputFileError(path, None, "a JSON identity spec", f"unreadable ({exc})") from exc
    if not isinstance(spec, dict) or spec.get("format") != IDENTITY_SPEC_FORMAT or not isinstance(spec.get("sample"), int):
        raise InputFileError(path, "format", f"{IDENTITY_SPEC_FORMAT!r} with an int 'sample'", repr(spec)[:80])
    bank = _sampled_bank(spec["sample"], int(spec.get("seed", 0)), template, out_dir, write_cache)
    betas = np.asarray(bank.betas, np.float32)
    betas = np.pad(betas, ((0, 0), (0, max(0, NUM_BETAS - betas.shape[1]))))
    digest = hashlib.sha256(np.ascontiguousarray(betas).tobytes()).hexdigest()
    source = f"spec:{path.name}:sample:{spec['sample']}:{spec.get('seed', 0)}"
    if template is not None and spec.get("template_hash") == template.content_hash and spec.get("betas_sha256") not in (None, digest):
        logging.getLogger(__name__).warning("%s: betas_sha256 %s... differs from the sampled bank's %s...",
                                            path, str(spec.get("betas_sha256"))[:12], digest[:12])
        source += ":betas-differ"
    return IdentityInput([str(i) for i in bank.ids], betas, source, {})


def _sampled_bank(n: int, seed: int, template: Template | None, out_dir: Path | None,
                  write_cache: bool = True) -> IdentityBank:
    """``{sample: N, seed: S}``: N bodies of the shipped population (draw_identities), the
    same on every machine. A template of one's own has no shipped population: its bodies
    are sampled from anny (needs the 'template' extra), cached in OUT/inputs."""
    template = template if template is not None else load_template()
    if fits_population(template):
        return draw_identities(n, seed, template)
    logging.getLogger(__name__).info("template %s has no shipped population: sampling %d bodies from anny",
                                     template.content_hash[:12], n)
    cached = None
    if out_dir is not None:
        cached = out_dir / "inputs" / f"identities-n{n}-seed{seed}-{template.content_hash[:12]}.npz"
        if cached.is_file():
            return load_identity_bank(cached)
    bank = sample_identity_bank(n, seed=seed, template=template)
    if cached is not None and write_cache:
        cached.parent.mkdir(parents=True, exist_ok=True)
        save_identity_bank(bank, cached)
    return bank


def write_builtin_motion_manifest(path: str | os.PathLike[str]) -> Path:
    """Synthesize the built-in clips into a temporary folder and write their manifest
    (``root: builtin:synth``), e.g. manifests/demo_motions.json after synth.py changed."""
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        folder = synth_motions(Path(tmp))
        motions = [MotionInput(p.name, str(p)) for p in sorted(folder.glob("*.bvh"))]
        write_motion_manifest(Path(path), motions, BUILTIN_SYNTH, licence="CC0-1.0 (procedural, mocagen.motion.synth)")
    return Path(path)
