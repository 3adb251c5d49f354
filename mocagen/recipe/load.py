"""Read a YAML recipe onto the dataclasses of ``mocagen.recipe.schema``.

``load_recipe(path, overrides=["render.resolution=[512,512]"]) -> Recipe``. Every
error is a RecipeError naming the file, the dotted key, what was expected and what
was found, with a "did you mean" for near-miss keys.
"""

from __future__ import annotations

import dataclasses
import difflib
import hashlib
import json
import math
import os
import re
import types
import typing
from pathlib import Path
from typing import Any, Literal, get_args, get_origin

import yaml

from mocagen.errors import RecipeError
from mocagen.files import not_a_file
from mocagen.recipe.schema import (
    CHANNEL_CHOICES,
    CHOICES,
    CODEC_LEVELS,
    LIMITS,
    MAX_CHUNK_BYTES,
    NEUTRAL_DEFAULTS,
    NON_CONTENT_KEYS,
    Bound,
    IdentitySource,
    Recipe,
)
from mocagen.recipe.yaml_text import DuplicateKeyError, load_yaml, yaml_problem

_MAX_RECIPE_BYTES = 1 << 20
# A recipe's YAML once aliases are expanded (what the loader deep-copies): at most this many
# nodes + string characters, and this many levels of nesting. A 648-byte alias bomb would
# expand to ~10^9 nodes; a real recipe is a few hundred.
MAX_EXPANDED_SIZE = 1 << 20
MAX_NESTING = 32


def scheduler_address(address: str) -> tuple[str, int] | None:
    """(host, port) of a dask scheduler address ``tcp://HOST:PORT`` (or ``tls://``), None if malformed."""
    from urllib.parse import urlsplit

    parts = urlsplit(address.strip())
    try:
        host, port = parts.hostname, parts.port
    except ValueError:
        return None
    if parts.scheme not in ("tcp", "tls") or not host or not port:
        return None
    return host, port


def load_recipe(path: str | os.PathLike[str], overrides: list[str] | tuple[str, ...] = ()) -> Recipe:
    """Load and validate a recipe file; ``overrides`` are ``key=value`` strings (``--set``)."""
    raw = read_yaml_mapping(path, "recipe")
    return recipe_from_dict(raw, str(path), overrides)


def read_yaml_mapping(path: str | os.PathLike[str], what: str = "recipe") -> dict[str, Any]:
    """A YAML file's top-level mapping ({} for an empty file), bounded: under 1 MiB, UTF-8,
    at most MAX_EXPANDED_SIZE once aliases are expanded. Every failure is one RecipeError
    line naming the file (recipes and the trainer's configs)."""
    path = Path(path)
    if not path.is_file():
        found = not_a_file(path)
        raise RecipeError(f"{path}: {what} file not found" if found == "no such file"
                          else f"{path}: expected a {what} file, found {found}")  # fmt: skip
    try:
        size = path.stat().st_size
        if size > _MAX_RECIPE_BYTES:
            raise RecipeError(f"{path}: expected a {what} under 1 MiB, found {size} bytes")
        data = path.read_bytes()
    except OSError as exc:
        raise RecipeError(f"{path}: cannot read ({exc.strerror or exc})") from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        raise RecipeError(f"{path}:{line}: expected UTF-8 text, found byte 0x{data[exc.start]:02x} "
                          f"at offset {exc.start}") from None
    raw = _parse_yaml(text, str(path))
    if raw is None:
        raw = {}
    if not isinstance(raw, dict):
        raise RecipeError(f"{path}: expected a mapping of sections at the top, found {type(raw).__name__}")
    return raw


def _parse_yaml(text: str, where: str) -> Any:
    """yaml.safe_load (a key given twice refused), then the expansion bound; errors are one
    line starting ``where:LINE:COLUMN``."""
    try:
        raw = load_yaml(text)
    except DuplicateKeyError as exc:
        at, _ = yaml_problem(exc)
        raise RecipeError(f"{where}:{at}: expected each key once in a mapping, found {exc.key!r} again "
                          f"(first at line {exc.first_line}); remove one of them") from None
    except yaml.YAMLError as exc:
        at, problem = yaml_problem(exc)
        raise RecipeError(f"{where}{':' + at if at else ''}: not valid YAML ({problem})") from None
    except RecursionError:
        raise RecipeError(f"{where}: expected at most {MAX_NESTING} levels of nesting, found more") from None
    except ValueError as exc:  # e.g. an int of more than 4,300 digits
        raise RecipeError(f"{where}: not valid YAML ({exc})") from None
    _check_expanded(raw, where)
    return raw


def _check_expanded(raw: Any, where: str) -> None:
    """Refuse YAML whose aliases expand beyond MAX_EXPANDED_SIZE, or that refers to itself.
    Sizes are memoized per object, so a shared (aliased) node is measured once."""
    sizes: dict[int, int] = {}
    active: set[int] = set()

    def size(x: Any, depth: int) -> int:
        if isinstance(x, str):
            return 1 + len(x)
        if not isinstance(x, (dict, list)):
            return 1
        key = id(x)
        if key in sizes:
            return sizes[key]
        if key in active:
            raise RecipeError(f"{where}: expected a recipe without recursive aliases, found one that contains itself")
        if depth > MAX_NESTING:
            raise RecipeError(f"{where}: expected at most {MAX_NESTING} levels of nesting, found more")
        active.add(key)
        items = [v for kv in x.items() for v in kv] if isinstance(x, dict) else x
        total = 1
        for item in items:
            total += size(item, depth + 1)
            if total > MAX_EXPANDED_SIZE:
                break
        active.discard(key)
        sizes[key] = total
        return total

    n = size(raw, 0)
    if n > MAX_EXPANDED_SIZE:
        raise RecipeError(f"{where}: expected YAML of at most {MAX_EXPANDED_SIZE} values and characters once "
                          f"aliases (*name) are expanded, found more than {MAX_EXPANDED_SIZE} (an alias bomb?)")


def recipe_from_dict(raw: dict[str, Any], origin: str = "<recipe>", overrides: list[str] | tuple[str, ...] = ()) -> Recipe:
    """Validate a plain dict (as read from YAML) and apply ``key=value`` overrides."""
    raw = json.loads(json.dumps(raw, default=str))  # deep copy, plain types
    for item in overrides:
        apply_override(raw, item, origin)
    recipe = _convert(Recipe, raw, "", origin)
    recipe = dataclasses.replace(recipe, source_path=origin)
    return _check_values(recipe, origin)


def parse_override(item: str, origin: str) -> tuple[str, Any]:
    """One ``--set a.b.c=value``: the dotted key and the value parsed as YAML (safe, a key
    given twice refused, bounded once expanded); errors are one RecipeError line starting ``origin``."""
    if "=" not in item:
        raise RecipeError(f"{origin}: --set {item!r}: expected KEY=VALUE, e.g. render.resolution=[224,224]")
    key, _, text = item.partition("=")
    key = key.strip()
    if not key or "" in key.split("."):
        raise RecipeError(f"{origin}: --set {item!r}: expected KEY=VALUE with a dotted key such as "
                          f"render.resolution, found key {key!r}")
    try:
        value = load_yaml(text)
    except DuplicateKeyError as exc:
        raise RecipeError(f"{origin}: --set {key}: value {text!r} names key {exc.key!r} twice") from None
    except yaml.YAMLError as exc:
        at, problem = yaml_problem(exc)
        raise RecipeError(f"{origin}: --set {key}: value {text!r}{' at ' + at if at else ''} is not valid YAML "
                          f"({problem})") from None
    except RecursionError:
        raise RecipeError(f"{origin}: --set {key}: expected at most {MAX_NESTING} levels of nesting") from None
    _check_expanded(value, f"{origin}: --set {key}")
    return key, value


def apply_override(raw: dict[str, Any], item: str, origin: str) -> None:
    """Apply one ``a.b.c=value`` (value parsed as YAML, ``parse_override``) to the nested dict ``raw``."""
    key, value = parse_override(item, origin)
    parts = key.split(".")
    node = raw
    for i, part in enumerate(parts[:-1]):
        child = node.get(part)
        if not isinstance(child, dict):
            # A string-or-mapping key (identities) or a missing section: start a mapping.
            child = {} if child is None or i < len(parts) - 2 or not isinstance(child, str) else {"path": child}
            node[part] = child
        node = child
    node[parts[-1]] = value


def recipe_to_dict(recipe: Any) -> dict[str, Any]:
    """The recipe as plain JSON-able data (tuples become lists)."""
    out = dataclasses.asdict(recipe)
    out.pop("source_path", None)
    return typing.cast(dict[str, Any], json.loads(json.dumps(out)))


def recipe_hash(recipe: Recipe) -> str:
    """sha256 of the keys that decide the dataset's content (not parallel, output.dir, name)."""
    data = recipe_to_dict(recipe)
    for key in NON_CONTENT_KEYS:
        node: Any = data
        *head, last = key.split(".")
        for part in head:
            node = node.get(part, {})
        node.pop(last, None)
    for key, neutral in NEUTRAL_DEFAULTS.items():
        section, last = key.split(".")
        if data.get(section, {}).get(last) == neutral:
            data[section].pop(last)
    return hashlib.sha256(json.dumps(data, sort_keys=True).encode()).hexdigest()


# ---------------------------------------------------------------- conversion


def _describe(tp: Any) -> str:
    origin = get_origin(tp)
    if tp is type(None):
        return "null"
    if dataclasses.is_dataclass(tp):
        return "a mapping"
    if origin is Literal:
        return " or ".join(repr(a) for a in get_args(tp))
    if origin in (typing.Union, types.UnionType):
        return " or ".join(_describe(a) for a in get_args(tp))
    if origin is tuple:
        args = get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            return f"a list of {_describe(args[0])}"
        return "[" + ", ".join(_describe(a) for a in args) + "]"
    return {int: "an int", float: "a number", bool: "true/false", str: "a string"}.get(tp, str(tp))


_EXPONENT = re.compile(r"[-+]?(\d+\.?\d*|\.\d+)[eE][-+]?\d+")


def _fail(origin: str, key: str, tp: Any, value: Any, hint: str = "") -> RecipeError:
    found = f"{value!r}" if not isinstance(value, (dict, list)) else json.dumps(value)
    if len(found) > 80:
        found = found[:77] + "..."
    msg = f"{origin}: {key}: expected {_describe(tp)}, found {found}"
    return RecipeError(msg + (f". {hint}" if hint else ""))


def _convert(tp: Any, value: Any, key: str, origin: str) -> Any:
    """Convert YAML ``value`` at dotted ``key`` to type ``tp``, or raise RecipeError."""
    if tp is IdentitySource:
        if isinstance(value, str):
            value = {"path": value}
    if dataclasses.is_dataclass(tp) and isinstance(tp, type):
        return _convert_dataclass(tp, value, key, origin)
    origin_tp = get_origin(tp)
    if origin_tp in (typing.Union, types.UnionType):
        args = get_args(tp)
        if value is None and type(None) in args:
            return None
        for arg in args:
            if arg is type(None):
                continue
            try:
                return _convert(arg, value, key, origin)
            except RecipeError:
                continue
        raise _fail(origin, key, tp, value)
    if origin_tp is Literal:
        if value in get_args(tp):
            return value
        close = difflib.get_close_matches(str(value), [str(a) for a in get_args(tp)], n=1)
        raise _fail(origin, key, tp, value, f"did you mean {close[0]!r}?" if close else "")
    if origin_tp is tuple:
        return _convert_tuple(tp, value, key, origin)
    if tp is bool:
        if isinstance(value, bool):
            return value
        raise _fail(origin, key, tp, value)
    if tp is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
        raise _fail(origin, key, tp, value)
    if tp is float:
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            try:
                return float(value)
            except OverflowError:  # an int beyond float range
                raise _fail(origin, key, tp, value, "it is too large") from None
        # YAML 1.1 (PyYAML) reads 1e-3 as a string: it wants 1.0e-3. Take the exponent form
        # a user writes anyway; anything else that is not finite decimal notation still fails.
        if isinstance(value, str) and _EXPONENT.fullmatch(value.strip()) and math.isfinite(float(value)):
            return float(value)
        raise _fail(origin, key, tp, value)
    if tp is str:
        if isinstance(value, str):
            return value
        raise _fail(origin, key, tp, value)
    raise RecipeError(f"{origin}: {key}: unsupported field type {tp}")  # pragma: no cover


def _convert_tuple(tp: Any, value: Any, key: str, origin: str) -> tuple[Any, ...]:
    args = get_args(tp)
    if len(args) == 2 and args[1] is Ellipsis:
        items = [value] if isinstance(value, str) else value
        if not isinstance(items, list):
            raise _fail(origin, key, tp, value)
        return tuple(_convert(args[0], v, f"{key}[{i}]", origin) for i, v in enumerate(items))
    if not isinstance(value, list) and len(set(args)) == 1 and args[0] is float:
        value = [value] * len(args)  # a single number for a [lo, hi] range
    if not isinstance(value, list) or len(value) != len(args):
        raise _fail(origin, key, tp, value)
    return tuple(_convert(a, v, f"{key}[{i}]", origin) for i, (a, v) in enumerate(zip(args, value, strict=True)))


def dataclass_from_mapping(cls: type, raw: Any, origin: str) -> Any:
    """Build dataclass ``cls`` from a YAML mapping with the recipe's checks (unknown keys with
    near-miss suggestions, types, nested sections); errors name ``origin`` and the dotted key.
    Shared by recipes and the trainer's configs."""
    return _convert_dataclass(cls, raw, "", origin)


def _convert_dataclass(tp: type, value: Any, key: str, origin: str) -> Any:
    if value is None:
        value = {}
    if not isinstance(value, dict):
        raise _fail(origin, key or "<top>", tp, value)
    hints = typing.get_type_hints(tp)
    names = [f.name for f in dataclasses.fields(tp) if f.name != "source_path"]
    kwargs: dict[str, Any] = {}
    for name, item in value.items():
        dotted = f"{key}.{name}" if key else str(name)
        if name not in names:
            raise RecipeError(f"{origin}: unknown key '{dotted}'" + _suggest(str(name), names, key))
        kwargs[name] = _convert(hints[name], item, dotted, origin)
    return tp(**kwargs)


def _suggest(name: str, names: list[str], key: str) -> str:
    close = difflib.get_close_matches(name, names, n=1, cutoff=0.6)
    if close:
        full = f"{key}.{close[0]}" if key else close[0]
        return f"; did you mean '{full}'?"
    return f"; expected one of: {', '.join(names)}"


# ---------------------------------------------------------------- value checks


def _check_values(r: Recipe, origin: str) -> Recipe:
    """Every value check a worker would otherwise fail on, in key order; returns the recipe
    with ``output.dir`` expanded (``~``)."""

    def bad(key: str, expected: str, found: Any, hint: str = "") -> RecipeError:
        return RecipeError(f"{origin}: {key}: expected {expected}, found {_show(found)}" + (f". {hint}" if hint else ""))

    for key, choices in CHOICES.items():
        got = _get(r, key)
        if got not in choices:
            close = difflib.get_close_matches(str(got), choices, n=1)
            raise bad(key, " or ".join(choices), got, f"did you mean {close[0]!r}?" if close else "")
    _check_sources(r, bad)
    comp = r.output.compression
    if comp.codec in CODEC_LEVELS:  # before the generic 0..22: name the codec's own range
        lo, hi = CODEC_LEVELS[comp.codec]
        if not lo <= comp.level <= hi:
            raise bad("output.compression.level", f"an int in {lo}..{hi} for codec {comp.codec!r}", comp.level)
    for key, bound in LIMITS.items():
        _check_bound(key, _get(r, key), bound, bad)
    for ch in r.render.channels:
        if ch not in CHANNEL_CHOICES:
            close = difflib.get_close_matches(ch, CHANNEL_CHOICES, n=1)
            raise bad("render.channels", "channels among " + ", ".join(CHANNEL_CHOICES), ch, f"did you mean {close[0]!r}?" if close else "")
    if "iuv" not in r.render.channels:
        raise bad("render.channels", "a list containing 'iuv'", list(r.render.channels))
    if len(set(r.render.channels)) != len(r.render.channels):
        raise bad("render.channels", "each channel once", list(r.render.channels))
    w, h = r.render.resolution
    if w != h:
        raise bad("render.resolution", "a square [S, S] (the crop is square)", [w, h])
    px = r.sampling.camera.person_px
    if px is not None and px[1] > w:
        raise bad("sampling.camera.person_px", f"[lo, hi] within the {w} px crop (render.resolution)", list(px))
    _check_chunks(r, bad)
    ident = r.sources.identities
    count = ident.random if ident.random is not None else ident.sample
    if count is not None and r.sampling.shapes_per_sequence > count:
        raise bad("sampling.shapes_per_sequence", f"at most the {count} identities of sources.identities",
                  r.sampling.shapes_per_sequence)
    if r.parallel.scheduler is not None and scheduler_address(r.parallel.scheduler) is None:
        raise bad("parallel.scheduler", "null or an address like tcp://HOST:PORT", r.parallel.scheduler)
    out_dir = _check_output_dir(r.output.dir, bad)
    return dataclasses.replace(r, output=dataclasses.replace(r.output, dir=out_dir))


BadFn = typing.Callable[..., RecipeError]


def _show(found: Any) -> str:
    if isinstance(found, tuple):
        found = list(found)
    text = repr(found)
    return text if len(text) <= 80 else text[:77] + "..."


def _hint(key: str) -> Any:
    """The type annotation of dotted ``key`` of Recipe."""
    tp: Any = Recipe
    for part in key.split("."):
        tp = typing.get_type_hints(tp)[part]
    return tp


def _check_bound(key: str, value: Any, bound: Bound, bad: BadFn) -> None:
    """A scalar, or every item of a tuple (and lo <= hi for a [lo, hi] number range)."""
    if value is None:
        return
    tp = _hint(key)
    if type(None) in get_args(tp):  # an optional key, given
        tp = next(a for a in get_args(tp) if a is not type(None))
    if isinstance(value, tuple):
        integer = get_args(tp)[0] is int
        if integer:
            if not all(bound.holds(v) for v in value):
                raise bad(key, f"{_describe(tp)} {bound.describe(True)}", value)
            return
        if not all(bound.holds(v) for v in value) or value[0] > value[1]:
            raise bad(key, f"[lo, hi] with lo <= hi, each {bound.describe(False)}", value)
        return
    integer = tp is int
    if not bound.holds(value):
        raise bad(key, f"{_describe(tp)} {bound.describe(integer)}", value)


def _check_sources(r: Recipe, bad: BadFn) -> None:
    ident = r.sources.identities
    given = [k for k in ("path", "sample", "random") if getattr(ident, k) is not None]
    if len(given) != 1:
        raise bad("sources.identities", "exactly one of a bank path, {sample: N} or {random: N}", dataclasses.asdict(ident))
    fallback = bool(r.sources.optional_motions and r.sources.fallback_motions)
    if not r.sources.motions and not r.sources.motion_manifest and not fallback:
        raise bad("sources.motions", "motion globs, 'builtin:synth', sources.motion_manifest or "
                  "sources.optional_motions with sources.fallback_motions", [])  # fmt: skip
    for key in ("motions", "optional_motions", "fallback_motions"):
        for i, m in enumerate(getattr(r.sources, key)):
            if not m.strip():
                raise bad(f"sources.{key}[{i}]", "a glob or file path", m)
            if "{corpus_root}" in m and not r.sources.corpus_root:
                raise bad("sources.corpus_root", f"a folder (sources.{key}[{i}] uses {{corpus_root}})", None)
    paths = {"sources.identities": ident.path, "sources.motion_manifest": r.sources.motion_manifest,
             "sources.motion_root": r.sources.motion_root, "sources.template": r.sources.template,
             "sources.corpus_root": r.sources.corpus_root,
             "split.lists": r.split.lists}
    for key, value in paths.items():
        if value is not None and not value.strip():
            raise bad(key, "null or a file path", value)
    jm = r.sources.joint_map
    if jm != "auto":
        from mocagen.retarget.maps import BUILTIN_MAPS

        if jm not in BUILTIN_MAPS and Path(jm).suffix.lower() not in (".yaml", ".yml"):
            raise bad("sources.joint_map", f"'auto', a built-in map ({', '.join(BUILTIN_MAPS)}) or a .yaml joint map file", jm)


def _check_chunks(r: Recipe, bad: BadFn) -> None:
    """HDF5 refuses chunks of 4 GiB or more: chunk_frames x the largest frame of a field."""
    from mocagen.shards.schema import FRAME_FIELDS, frame_nbytes

    w, h = r.render.resolution
    sizes = frame_nbytes(r.render.channels, h, w)
    comp = r.output.compression
    for key, frames, image in (("output.compression.chunk_frames", comp.chunk_frames, True),
                               ("output.compression.gt_chunk_frames", comp.gt_chunk_frames, False)):
        biggest, name = max((n, f) for f, n in sizes.items() if FRAME_FIELDS[f].is_image == image)
        if frames * biggest > MAX_CHUNK_BYTES:
            most = MAX_CHUNK_BYTES // biggest
            raise bad(key, f"an int in 1..{most} (HDF5 chunks under 4 GiB: {name} is {biggest} bytes a frame "
                           f"at {w}x{h})", frames)


def _check_output_dir(value: str, bad: BadFn) -> str:
    """``~`` expanded; empty, the filesystem root and the home directory itself refused."""
    if not value.strip():
        raise bad("output.dir", "a dataset directory", value)
    expanded = os.path.expanduser(value)
    resolved = Path(expanded).resolve()
    if resolved == Path(resolved.anchor):
        raise bad("output.dir", "a dataset directory, not the filesystem root", value)
    home = Path.home().resolve()
    if resolved == home:
        raise bad("output.dir", f"a dataset directory, not the home directory itself ({home})", value)
    return expanded


def _get(obj: Any, dotted: str) -> Any:
    for part in dotted.split("."):
        obj = getattr(obj, part)
    return obj
