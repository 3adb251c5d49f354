"""Body template: 58-joint skeleton, shape space, IUV atlas, numpy FK + LBS."""

from mocagen.body.lbs import PosedBody, ShapedBody, forward_kinematics, pose_body
from mocagen.body.skeleton import JOINT_INDEX, JOINT_NAMES, NUM_JOINTS, PARENTS
from mocagen.body.template import Template, default_template_path, load_template

__all__ = [
    "JOINT_INDEX", "JOINT_NAMES", "NUM_JOINTS", "PARENTS",
    "PosedBody", "ShapedBody", "Template", "default_template_path", "forward_kinematics",
    "load_template", "pose_body",
]  # fmt: skip
