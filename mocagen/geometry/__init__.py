"""Pure math every stage may use (numpy only, imports no other mocagen stage):

* ``rotations``: axis-angle, matrices, quaternions, Euler angles, slerp.
* ``projection``: the camera model (K, R, t), projection, crops, framing, weak perspective.
"""
