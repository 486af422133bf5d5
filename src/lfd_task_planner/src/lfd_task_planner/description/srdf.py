"""The part of MoveIt's SRDF this project uses: planning groups (chains, joints, links),
named group states (the cell's `home`, its default start), end effectors and disabled
collision pairs, as dataclasses that read and write the XML."""
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field

REASONS = ("Adjacent", "Default", "Always", "Never", "User")


class SrdfError(ValueError):
    """The SRDF text cannot be read (says which element is wrong)."""


@dataclass
class Group:
    """A planning group: serial chains (base, tip) and/or explicit joints and links."""
    name: str
    chains: list = field(default_factory=list)     # [(base_link, tip_link)]
    joints: list = field(default_factory=list)
    links: list = field(default_factory=list)


@dataclass
class GroupState:
    """A named configuration of a group (MoveIt's group_state): joint name -> value."""
    name: str
    group: str
    joints: dict = field(default_factory=dict)


@dataclass
class EndEffector:
    name: str
    parent_link: str
    group: str
    parent_group: str = ""


@dataclass
class DisabledCollision:
    link1: str
    link2: str
    reason: str = "User"


@dataclass
class Srdf:
    """Semantic description of one robot (name must equal the URDF robot name)."""
    name: str
    groups: list = field(default_factory=list)
    end_effectors: list = field(default_factory=list)
    disabled_collisions: list = field(default_factory=list)
    comment: str = ""
    group_states: list = field(default_factory=list)

    def group(self, name):
        for g in self.groups:
            if g.name == name:
                return g
        raise KeyError(f"no group '{name}'")

    def group_state(self, name, group=None):
        """The group state of that name (of that group, when given), or None."""
        for st in self.group_states:
            if st.name == name and (group is None or st.group == group):
                return st
        return None

    def disabled_pairs(self):
        """{frozenset((link1, link2))} of every disabled collision."""
        return {frozenset((d.link1, d.link2)) for d in self.disabled_collisions}

    def reasons(self):
        """Number of disabled pairs per reason, in REASONS order."""
        counts = {r: 0 for r in REASONS}
        for d in self.disabled_collisions:
            counts[d.reason] = counts.get(d.reason, 0) + 1
        return counts

    def to_xml(self):
        """SRDF text (indented, a trailing newline; identical for equal models)."""
        root = ET.Element("robot", name=self.name)
        if self.comment:
            root.append(ET.Comment(f" {self.comment} "))
        for g in self.groups:
            ge = ET.SubElement(root, "group", name=g.name)
            for base, tip in g.chains:
                ET.SubElement(ge, "chain", base_link=base, tip_link=tip)
            for j in g.joints:
                ET.SubElement(ge, "joint", name=j)
            for link in g.links:
                ET.SubElement(ge, "link", name=link)
        for st in self.group_states:
            se = ET.SubElement(root, "group_state", name=st.name, group=st.group)
            for joint, value in st.joints.items():
                ET.SubElement(se, "joint", name=joint, value=repr(float(value)))
        for e in self.end_effectors:
            attrs = {"name": e.name, "parent_link": e.parent_link, "group": e.group}
            if e.parent_group:
                attrs["parent_group"] = e.parent_group
            ET.SubElement(root, "end_effector", attrs)
        for d in self.disabled_collisions:
            ET.SubElement(root, "disable_collisions", link1=d.link1, link2=d.link2, reason=d.reason)
        ET.indent(root, space="    ")
        return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def _attr(element, name):
    value = element.get(name)
    if value is None:
        raise SrdfError(f"<{element.tag}> lacks the attribute '{name}'")
    return value


def parse(xml):
    """Srdf from SRDF text; elements this model does not cover are skipped."""
    try:
        root = ET.fromstring(xml, parser=ET.XMLParser(target=ET.TreeBuilder(insert_comments=True)))
    except ET.ParseError as exc:
        raise SrdfError(f"cannot parse the SRDF: {exc}") from exc
    if root.tag != "robot":
        raise SrdfError(f"the root element is <{root.tag}>, not <robot>")
    out = Srdf(name=root.get("name", ""))
    for node in root:
        if not isinstance(node.tag, str):              # comments
            if not out.comment and node.text:
                out.comment = node.text.strip()
            continue
        if node.tag == "group":
            g = Group(_attr(node, "name"))
            for child in node:
                if child.tag == "chain":
                    g.chains.append((_attr(child, "base_link"), _attr(child, "tip_link")))
                elif child.tag == "joint":
                    g.joints.append(_attr(child, "name"))
                elif child.tag == "link":
                    g.links.append(_attr(child, "name"))
            out.groups.append(g)
        elif node.tag == "group_state":
            st = GroupState(_attr(node, "name"), _attr(node, "group"))
            for child in node:
                if child.tag == "joint":
                    value = _attr(child, "value")
                    try:
                        st.joints[_attr(child, "name")] = float(value.split()[0])
                    except (ValueError, IndexError):
                        raise SrdfError(f"group_state '{st.name}': joint '{child.get('name')}' has the "
                                        f"value {value!r}, not a number") from None
            out.group_states.append(st)
        elif node.tag == "end_effector":
            out.end_effectors.append(EndEffector(_attr(node, "name"), _attr(node, "parent_link"),
                                                 _attr(node, "group"), node.get("parent_group", "")))
        elif node.tag == "disable_collisions":
            out.disabled_collisions.append(DisabledCollision(_attr(node, "link1"), _attr(node, "link2"),
                                                             node.get("reason", "User")))
    return out
