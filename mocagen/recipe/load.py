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
import os
import types
import typing
from pathlib import Path
from typing import Any, Literal, get_args, get_origin

import yaml

from mocagen.errors import RecipeError
from mocagen.recipe.schema import (
    CHANNEL_CHOICES,
    CHOICES,
    NON_CONTENT_KEYS,
    IdentitySource,
    Recipe,
)

_MAX_RECIPE_BYTES = 1 << 20


def load_recipe(path: str | os.PathLike[str], overrides: list[str] | tuple[str, ...] = ()) -> Recipe:
    """Load and validate a recipe file; ``overrides`` are ``key=value`` strings (``--set``)."""
    path = Path(path)
    if not path.is_file():
        raise RecipeError(f"{path}: recipe file not found")
    if path.stat().st_size > _MAX_RECIPE_BYTES:
        raise RecipeError(f"{path}: expected a recipe under 1 MiB, found {path.stat().st_size} bytes")
    try:
        raw = yaml.safe_load(path.read_text(encoding="utf-8"))
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f":{mark.line + 1}" if mark is not None else ""
        raise RecipeError(f"{path}{where}: not valid YAML ({getattr(exc, 'problem', exc)})") from exc
    if raw is None:
        raw = {}
    if not isinstance(raw, dict):
        raise RecipeError(f"{path}: expected a mapping of sections at the top, found {type(raw).__name__}")
    return recipe_from_dict(raw, str(path), overrides)


def recipe_from_dict(raw: dict[str, Any], origin: str = "<recipe>", overrides: list[str] | tuple[str, ...] = ()) -> Recipe:
    """Validate a plain dict (as read from YAML) and apply ``key=value`` overrides."""
    raw = json.loads(json.dumps(raw, default=str))  # deep copy, plain types
    for item in overrides:
        apply_override(raw, item, origin)
    recipe = _convert(Recipe, raw, "", origin)
    recipe = dataclasses.replace(recipe, source_path=origin)
    _check_values(recipe, origin)
    return recipe


def apply_override(raw: dict[str, Any], item: str, origin: str) -> None:
    """Apply one ``a.b.c=value`` (value parsed as YAML) to the nested dict ``raw``."""
    if "=" not in item:
        raise RecipeError(f"{origin}: --set {item!r}: expected KEY=VALUE, e.g. render.resolution=[224,224]")
    key, _, text = item.partition("=")
    key = key.strip()
    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise RecipeError(f"{origin}: --set {key}: value {text!r} is not valid YAML ({exc})") from exc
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


def _check_values(r: Recipe, origin: str) -> None:
    def bad(key: str, expected: str, found: Any, hint: str = "") -> RecipeError:
        return RecipeError(f"{origin}: {key}: expected {expected}, found {found!r}" + (f". {hint}" if hint else ""))

    for key, choices in CHOICES.items():
        got = _get(r, key)
        if got not in choices:
            close = difflib.get_close_matches(str(got), choices, n=1)
            raise bad(key, " or ".join(choices), got, f"did you mean {close[0]!r}?" if close else "")
    for ch in r.render.channels:
        if ch not in CHANNEL_CHOICES:
            close = difflib.get_close_matches(ch, CHANNEL_CHOICES, n=1)
            raise bad("render.channels", "channels among " + ", ".join(CHANNEL_CHOICES), ch, f"did you mean {close[0]!r}?" if close else "")
    if "iuv" not in r.render.channels:
        raise bad("render.channels", "a list containing 'iuv'", list(r.render.channels))
    w, h = r.render.resolution
    if not (16 <= w <= 4096 and 16 <= h <= 4096):
        raise bad("render.resolution", "[width, height] in 16..4096", [w, h])
    positive = {
        "sampling.shapes_per_sequence": r.sampling.shapes_per_sequence,
        "sampling.frame_stride": r.sampling.frame_stride,
        "output.compression.chunk_frames": r.output.compression.chunk_frames,
        "output.compression.gt_chunk_frames": r.output.compression.gt_chunk_frames,
    }
    for key, val in positive.items():
        if val < 1:
            raise bad(key, "an int >= 1", val)
    if r.sampling.max_frames is not None and r.sampling.max_frames < 1:
        raise bad("sampling.max_frames", "null or an int >= 1", r.sampling.max_frames)
    if not 0.0 < r.split.train_fraction < 1.0:
        raise bad("split.train_fraction", "a number strictly between 0 and 1", r.split.train_fraction)
    if r.output.shard_size_mb <= 0:
        raise bad("output.shard_size_mb", "a positive number of MB", r.output.shard_size_mb)
    if r.parallel.workers < 0:
        raise bad("parallel.workers", "an int >= 0 (0 = one per CPU)", r.parallel.workers)
    ident = r.sources.identities
    given = [k for k in ("path", "sample", "random") if getattr(ident, k) is not None]
    if len(given) != 1:
        raise bad("sources.identities", "exactly one of a bank path, {sample: N} or {random: N}", dataclasses.asdict(ident))
    if not r.sources.motions and not r.sources.motion_manifest:
        raise bad("sources.motions", "motion globs, 'builtin:synth' or sources.motion_manifest", [])
    for key, rng in (("sampling.camera.distance_m", r.sampling.camera.distance_m), ("sampling.camera.fov_deg", r.sampling.camera.fov_deg)):
        if rng[0] > rng[1] or rng[0] <= 0:
            raise bad(key, "[lo, hi] with 0 < lo <= hi", list(rng))


def _get(obj: Any, dotted: str) -> Any:
    for part in dotted.split("."):
        obj = getattr(obj, part)
    return obj
