"""Split plan: disjoint by sequence and identity, MOCA counts, balanced, seeded."""

from __future__ import annotations

import numpy as np
import pytest

from mocagen.errors import RecipeError
from mocagen.sampling.split import derive_rng, make_split, train_count


def test_moca_counts() -> None:
    assert train_count(2446, 0.9) == 2201
    assert train_count(2781, 0.9) == 2502
    assert train_count(2, 0.9) == 1 and train_count(1, 0.9) == 1
    assert train_count(10, 0.9, explicit=3) == 3
    with pytest.raises(RecipeError, match="train_sequences: expected 1..9"):
        train_count(10, 0.9, explicit=10, what="sequences")


def test_disjoint_and_balanced() -> None:
    seqs = [f"s{i:03d}" for i in range(200)]
    ids = [f"b{i:03d}" for i in range(230)]
    plan = make_split(seqs, ids, 0.9, 8, seed=5)
    assert plan.sequence_split.count("train") == 180 and plan.identity_split.count("train") == 207
    assert plan.sequence_split[:180] == ("train",) * 180  # MOCA: the first ones
    a = plan.assignments
    assert a.shape == (200, 8)
    for s, split in enumerate(plan.sequence_split):
        assert len(set(a[s])) == 8  # distinct identities per sequence
        assert all(plan.identity_split[i] == split for i in a[s])
    train_ids = set(a[:180].ravel())
    test_ids = set(a[180:].ravel())
    assert not train_ids & test_ids
    assert len(train_ids) == 207 and len(test_ids) == 23  # every identity is used
    uses = np.bincount(a[:180].ravel(), minlength=230)[:207]
    assert uses.max() - uses.min() <= 1  # 1440 slots over 207 bodies: 6 or 7 each


def test_seeded_and_order_independent() -> None:
    seqs = [f"s{i}" for i in range(20)]
    ids = [f"b{i}" for i in range(20)]
    a = make_split(seqs, ids, 0.8, 3, seed=1, order="shuffled")
    b = make_split(seqs, ids, 0.8, 3, seed=1, order="shuffled")
    c = make_split(seqs, ids, 0.8, 3, seed=2, order="shuffled")
    assert a.sequence_split == b.sequence_split and np.array_equal(a.assignments, b.assignments)
    assert a.sequence_split != c.sequence_split or not np.array_equal(a.assignments, c.assignments)
    x = derive_rng(3, "camera", "seq/a").random(4)
    assert np.array_equal(x, derive_rng(3, "camera", "seq/a").random(4))
    assert not np.array_equal(x, derive_rng(3, "camera", "seq/b").random(4))


def test_too_few_identities() -> None:
    with pytest.raises(RecipeError, match="shapes_per_sequence: expected at most 1 \\(the test split has 1"):
        make_split(["a", "b", "c"], ["x", "y", "z"], 0.7, 2, seed=0)


def test_groups_stay_on_one_side() -> None:
    from mocagen.sampling.split import split_groups

    groups = [f"g{i % 7}" for i in range(40)]  # 7 groups of 5-6 sequences, interleaved
    ids = [f"b{i}" for i in range(20)]
    for order in ("given", "shuffled"):
        plan = make_split([f"s{i:02d}" for i in range(40)], ids, 0.75, 2, seed=3, order=order, groups=groups)
        side = {g: {s for g2, s in zip(groups, plan.sequence_split, strict=True) if g2 == g} for g in set(groups)}
        assert all(len(s) == 1 for s in side.values())
        assert 30 <= plan.sequence_split.count("train") <= 35  # whole groups until >= 30 of 40
    given = split_groups(groups, 30, "given", derive_rng(0, "x"))
    assert {g for g, s in zip(groups, given, strict=True) if s == "test"} == {"g5", "g6"}  # sorted: g0..g4 train
    assert split_groups(["a", "a", "b"], 3, "given", derive_rng(0, "x")) == ["train", "train", "test"]  # one group stays test
    tested = split_groups(groups, 1, "given", derive_rng(0, "x"), test_groups=("g[36]",))
    assert {g for g, s in zip(groups, tested, strict=True) if s == "test"} == {"g3", "g6"}


def test_group_errors() -> None:
    from mocagen.sampling.split import split_groups

    with pytest.raises(RecipeError, match="split.group_by: expected at least 2 groups to split, found 1 \\('cmu' holds all 3"):
        split_groups(["cmu"] * 3, 2, "given", derive_rng(0, "x"))
    with pytest.raises(RecipeError, match="split.test_groups: expected patterns matching at least one of the 2 groups"):
        split_groups(["a", "b"], 1, "given", derive_rng(0, "x"), test_groups=("c*",))
    with pytest.raises(RecipeError, match="split.test_groups: expected patterns matching at least one of the 1 groups \\(cmu\\)"):
        split_groups(["cmu"] * 3, 2, "given", derive_rng(0, "x"), test_groups=("bandai",))
    # every group matched: an evaluation set, one group or several
    assert split_groups(["a", "b", "a"], 1, "given", derive_rng(0, "x"), test_groups=("*",)) == ["test"] * 3
    assert split_groups(["a", "a"], 1, "given", derive_rng(0, "x"), test_groups=("a",)) == ["test"] * 2


def test_singleton_groups_split_as_sequences() -> None:
    seqs = [f"s{i}" for i in range(20)]
    ids = [f"b{i}" for i in range(20)]
    plain = make_split(seqs, ids, 0.8, 3, seed=1, order="shuffled")
    grouped = make_split(seqs, ids, 0.8, 3, seed=1, order="shuffled", groups=list(seqs))
    assert plain.sequence_split == grouped.sequence_split
