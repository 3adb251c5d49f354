"""The train/test split, disjoint by sequence AND by identity, and seeded generators.

MOCA: the first 90% of sequences and of bodies are train, the rest test; a train
sequence is rendered with train bodies only. ``make_split`` does that for any
counts; ``assign_identities`` gives every sequence ``k`` distinct bodies of its own
split, cycling through a seeded permutation so each body is used about equally.

Every random choice of a build draws from ``derive_rng(seed, purpose, *ids)``: a
generator seeded from the recipe seed and stable hashes of the ids (sequence id,
identity id), never from call order or worker count.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mocagen.errors import InputFileError, RecipeError
from mocagen.files import json_loads, write_atomic

SPLITS = ("train", "test")


def stable_int(text: str) -> int:
    """A 64-bit integer fixed by ``text`` (sha256), the same on every machine."""
    return int.from_bytes(hashlib.sha256(text.encode("utf-8")).digest()[:8], "little")


def derive_rng(seed: int, purpose: str, *ids: str) -> np.random.Generator:
    """Generator for one random choice, e.g. ``derive_rng(seed, "camera", seq_id)``."""
    return np.random.default_rng([int(seed) & 0xFFFFFFFFFFFFFFFF, stable_int(purpose), *(stable_int(i) for i in ids)])


def train_count(n: int, train_fraction: float, explicit: int | None = None, what: str = "items") -> int:
    """Number of train items among ``n``: ``explicit`` or floor(n * fraction), keeping at
    least one item in each split when n >= 2 (MOCA: 2,446 -> 2,201; 2,781 -> 2,502)."""
    if explicit is not None:
        if not 0 < explicit < n:
            raise RecipeError(f"split.train_{what}: expected 1..{n - 1} (there are {n} {what}), found {explicit}")
        return explicit
    if n < 2:
        return n
    return min(max(int(math.floor(n * train_fraction + 1e-9)), 1), n - 1)


@dataclass(frozen=True)
class SplitPlan:
    """Split of every sequence and identity, and the identities of every sequence.

    Attributes:
        sequence_split: (S,) "train" / "test" per sequence (input order).
        identity_split: (N,) "train" / "test" per identity.
        assignments: (S, k) int64 identity indices rendered with each sequence.
    """

    sequence_split: tuple[str, ...]
    identity_split: tuple[str, ...]
    assignments: np.ndarray


def split_indices(n: int, n_train: int, order: str, rng: np.random.Generator) -> list[str]:
    """Split label per item: the first ``n_train`` (given order, or a seeded shuffle) train."""
    labels = ["test"] * n
    rank = np.arange(n) if order == "given" else rng.permutation(n)
    for i in rank[:n_train]:
        labels[int(i)] = "train"
    return labels


def split_groups(groups: list[str], n_train: int, order: str, rng: np.random.Generator,
                 test_groups: tuple[str, ...] = ()) -> list[str]:  # fmt: skip
    """Split label per item, whole groups at a time (items of a group share their label).

    ``test_groups`` (fnmatch patterns) given: the groups matching one are test, the rest
    train; when every group matches, every sequence is test (an evaluation set). Otherwise
    groups are taken in sorted order (or a seeded shuffle) into train while train holds
    fewer than ``n_train`` items; at least one group stays in each split.
    Raises RecipeError when there are fewer than 2 groups to split or no group matches."""
    from fnmatch import fnmatchcase

    names = sorted(set(groups))
    if test_groups:
        test = {g for g in names if any(fnmatchcase(g, pat) for pat in test_groups)}
        if not test:
            raise RecipeError(f"split.test_groups: expected patterns matching at least one of the {len(names)} "
                              f"groups ({', '.join(names[:6])}{' ...' if len(names) > 6 else ''}), found none matched")  # fmt: skip
        return ["test" if g in test else "train" for g in groups]
    if len(names) < 2 and len(groups) >= 2:
        raise RecipeError(f"split.group_by: expected at least 2 groups to split, found {len(names)} "
                          f"({names[0]!r} holds all {len(groups)} sequences); group by subject or content, or none")  # fmt: skip
    size = {g: 0 for g in names}
    for g in groups:
        size[g] += 1
    ranked = names if order == "given" else [names[int(i)] for i in rng.permutation(len(names))]
    train: set[str] = set()
    count = 0
    for g in ranked[:-1]:  # the last group always stays in test
        if count >= n_train:
            break
        train.add(g)
        count += size[g]
    return ["train" if g in train else "test" for g in groups]


def assign_identities(
    sequence_split: list[str] | tuple[str, ...],
    identity_split: list[str] | tuple[str, ...],
    k: int,
    seed: int,
) -> np.ndarray:
    """(S, k) identity indices per sequence: k distinct identities of the sequence's split.

    Slot j of the p-th sequence of a split takes identity ``perm[(p * k + j) % N]`` of that
    split's N identities, ``perm`` a permutation seeded by (seed, split).
    """
    out = np.zeros((len(sequence_split), k), dtype=np.int64)
    for split in SPLITS:
        seqs = [i for i, s in enumerate(sequence_split) if s == split]
        ids = np.array([i for i, s in enumerate(identity_split) if s == split], dtype=np.int64)
        if not seqs:
            continue
        if len(ids) < k:
            raise RecipeError(
                f"sampling.shapes_per_sequence: expected at most {len(ids)} (the {split} split has "
                f"{len(ids)} identities), found {k}; lower it or add identities"
            )
        perm = ids[derive_rng(seed, "identities", split).permutation(len(ids))]
        for p, s in enumerate(seqs):
            out[s] = perm[(p * k + np.arange(k)) % len(ids)]
    return out


def split_from_labels(sequence_split: list[str], identity_split: list[str], shapes_per_sequence: int, seed: int) -> SplitPlan:
    """A SplitPlan from explicit labels (split lists)."""
    return SplitPlan(tuple(sequence_split), tuple(identity_split),
                     assign_identities(sequence_split, identity_split, shapes_per_sequence, seed))


def make_split(
    sequence_ids: list[str],
    identity_ids: list[str],
    train_fraction: float,
    shapes_per_sequence: int,
    seed: int,
    train_sequences: int | None = None,
    train_identities: int | None = None,
    order: str = "given",
    groups: list[str] | None = None,
    test_groups: tuple[str, ...] = (),
) -> SplitPlan:
    """Split sequences and identities, and give each sequence its identities.

    ``groups`` (one per sequence): split whole groups (``split_groups``); None or every
    sequence its own group without ``test_groups``: split by sequence."""
    n_seq = train_count(len(sequence_ids), train_fraction, train_sequences, "sequences")
    n_id = train_count(len(identity_ids), train_fraction, train_identities, "identities")
    if groups is not None and (test_groups or len(set(groups)) < len(groups)):
        seq_split = split_groups(groups, n_seq, order, derive_rng(seed, "split-groups"), test_groups)
    else:
        seq_split = split_indices(len(sequence_ids), n_seq, order, derive_rng(seed, "split-sequences"))
    id_split = split_indices(len(identity_ids), n_id, order, derive_rng(seed, "split-identities"))
    if len(sequence_ids) >= 2 and len(identity_ids) < 2:
        raise RecipeError(
            f"sources.identities: expected at least 2 identities to split by identity, found {len(identity_ids)}"
        )
    assignments = assign_identities(seq_split, id_split, shapes_per_sequence, seed)
    return SplitPlan(tuple(seq_split), tuple(id_split), assignments)


SPLIT_LISTS_FORMAT = "mocagen-split-lists"


def read_split_lists(path: str | Path) -> dict[str, dict[str, Any]]:
    """Read a split-list file::

        {"format": "mocagen-split-lists", "version": 1,
         "sequences": {"train": ["walk.bvh", {"id": "run.bvh", "sha256": "..."}], "test": [...]},
         "identities": {"train": ["id0000", ...], "test": [...]}}

    Returns ``{"sequences": {id: split}, "identities": {id: split}}`` plus
    ``{"sha256": {sequence id: sha256 or None}}``. Raises InputFileError when malformed or
    when an id is listed in both splits.
    """
    path = Path(path)
    try:
        data = json_loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputFileError(path, None, "a JSON split-list file", f"unreadable ({exc})") from exc
    if not isinstance(data, dict) or data.get("format") != SPLIT_LISTS_FORMAT:
        raise InputFileError(path, "format", repr(SPLIT_LISTS_FORMAT), repr(data.get("format") if isinstance(data, dict) else data))
    out: dict[str, dict[str, Any]] = {"sequences": {}, "identities": {}, "sha256": {}}
    for kind in ("sequences", "identities"):
        section = data.get(kind)
        if not isinstance(section, dict):
            raise InputFileError(path, kind, "{train: [...], test: [...]}", type(section).__name__)
        for split in SPLITS:
            for i, entry in enumerate(section.get(split, [])):
                ident = entry.get("id") if isinstance(entry, dict) else entry
                if not isinstance(ident, str):
                    raise InputFileError(path, f"{kind}.{split}[{i}]", "an id string or {id, sha256}", entry)
                if ident in out[kind]:
                    raise InputFileError(path, f"{kind}.{split}[{i}]", "each id in one split only", f"{ident!r} twice")
                out[kind][ident] = split
                if kind == "sequences":
                    out["sha256"][ident] = entry.get("sha256") if isinstance(entry, dict) else None
    return out


def write_split_lists(path: str | Path, sequences: list[tuple[str, str, str]], identities: list[tuple[str, str]]) -> None:
    """Write a split-list file from (id, split, sha256) sequences and (id, split) identities."""
    doc = {
        "format": SPLIT_LISTS_FORMAT, "version": 1,
        "sequences": {s: [{"id": i, "sha256": h} for i, sp, h in sequences if sp == s] for s in SPLITS},
        "identities": {s: [i for i, sp in identities if sp == s] for s in SPLITS},
    }  # fmt: skip
    write_atomic(path, json.dumps(doc, indent=1) + "\n")
