"""Helpers for the motion reader tests: small synthetic BVH texts."""

from __future__ import annotations

import pytest

SMALL_BVH = """HIERARCHY
ROOT Hips
{
\tOFFSET 0 0 0
\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
\tJOINT Spine
\t{
\t\tOFFSET 0 10 0
\t\tCHANNELS 3 Zrotation Yrotation Xrotation
\t\tJOINT Head
\t\t{
\t\t\tOFFSET 0 20 0
\t\t\tCHANNELS 6 Xposition Yposition Zposition Xrotation Yrotation Zrotation
\t\t\tEnd Site
\t\t\t{
\t\t\t\tOFFSET 0 5 0
\t\t\t}
\t\t}
\t}
\tJOINT Leg
\t{
\t\tOFFSET 5 -40 0
\t\tCHANNELS 3 Yrotation Zrotation Xrotation
\t\tEnd Site
\t\t{
\t\t\tOFFSET 0 -45 0
\t\t}
\t}
}
MOTION
Frames: 3
Frame Time: .0333333
1 90 2  10 20 30  0 0 0  0 21 0 0 0 0  0 0 0
1 91 2  0 0 0  40 50 60  0 22 0 0 90 0  0 0 0
1 92 2  0 0 0  0 0 0  0 23 0 0 0 0  5 -6 7
"""


@pytest.fixture
def small_bvh() -> str:
    """A 4-joint BVH: 6-channel root (ZXY), 3-channel ZYX, 6-channel child (XYZ),
    3-channel YZX; cm-sized (body height 1.4 m at 0.01 m/unit); 3 frames at 30 fps."""
    return SMALL_BVH
