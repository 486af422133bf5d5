"""A robot cell as the nodes load it: the model from robot_description, its planning groups
and allowed collisions from robot_description_semantic, and a lazily built collision
checker (building FCL geometry costs time a pure IK request should not pay)."""
from dataclasses import dataclass, field

from .robot_model import RobotModel


@dataclass
class Robot:
    model: RobotModel
    groups: dict                     # group name -> (base link, tip link)
    disabled_pairs: set = field(default_factory=set)
    _checker: object = None

    @property
    def checker(self):
        if self._checker is None:
            from .collision import CollisionChecker
            self._checker = CollisionChecker(self.model, self.disabled_pairs)
        return self._checker

    def in_collision(self, positions):
        return self.checker.in_collision(positions)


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
