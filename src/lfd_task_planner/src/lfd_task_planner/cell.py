"""A robot cell as the nodes load it: the model from robot_description, and its planning
groups and allowed collisions from robot_description_semantic."""
from dataclasses import dataclass, field

from .robot_model import RobotModel


@dataclass
class Robot:
    model: RobotModel
    groups: dict                     # group name -> (base link, tip link)
    disabled_pairs: set = field(default_factory=set)


def load_robot(urdf_xml, srdf_xml=""):
    """Robot from the description strings; without an SRDF the ROS-Industrial convention
    gives the group `manipulator` = base_link -> tool0 and no allowed collisions."""
    model = RobotModel.from_xml(urdf_xml)
    groups, disabled = {}, set()
    if srdf_xml.strip():
        from . import srdf
        semantic = srdf.parse(srdf_xml)
        for group in semantic.groups:
            if group.chains:
                groups[group.name] = tuple(group.chains[0])
        disabled = {frozenset((d.link1, d.link2)) for d in semantic.disabled_collisions}
    if not groups and "tool0" in model.links and "base_link" in model.links:
        groups["manipulator"] = ("base_link", "tool0")
    return Robot(model, groups, disabled)
