import numpy as np

from mocagen.body.skeleton import (
    FLIP_PERMUTATION,
    JOINT_NAMES,
    NUM_JOINTS,
    PARENTS,
    SMPL24_INDEX,
    SMPL24_NAMES,
)


def test_58_joints_parents_first():
    assert NUM_JOINTS == 58 and len(set(JOINT_NAMES)) == 58
    assert PARENTS[0] == -1
    assert all(0 <= PARENTS[i] < i for i in range(1, 58))


def test_fingers_fourteen_per_hand_and_extras():
    for side in ("left", "right"):
        fingers = [n for n in JOINT_NAMES if n.startswith(side) and any(f in n for f in ("thumb", "index", "middle", "ring", "pinky"))]
        assert len(fingers) == 14
    for extra in ("spine4", "spine5", "neck2", "neck3", "head_top"):
        assert extra in JOINT_NAMES
    # SMPL's hand sits at the base of the middle finger: the middle finger continues from it.
    assert JOINT_NAMES[PARENTS[JOINT_NAMES.index("left_middle2")]] == "left_hand"


def test_flip_permutation_is_an_involution_swapping_sides():
    assert np.array_equal(FLIP_PERMUTATION[FLIP_PERMUTATION], np.arange(58))
    for i, name in enumerate(JOINT_NAMES):
        other = JOINT_NAMES[FLIP_PERMUTATION[i]]
        if name.startswith("left_"):
            assert other == "right_" + name[5:]
        elif not name.startswith("right_"):
            assert other == name
    # flipping keeps the tree: parent of flip(i) is flip(parent(i))
    assert np.array_equal(PARENTS[FLIP_PERMUTATION][1:], FLIP_PERMUTATION[PARENTS[1:]])


def test_smpl24_map():
    assert len(SMPL24_INDEX) == 24 and len(set(SMPL24_INDEX.tolist())) == 24
    assert [JOINT_NAMES[i] for i in SMPL24_INDEX] == list(SMPL24_NAMES)
