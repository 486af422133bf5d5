"""KUKA RSI's XML datagrams as kuka_rsi_hw_interface exchanges them with a KRC4 (facts:
ros-industrial/kuka_experimental kuka_rsi_hw_interface, rsi_state.h, rsi_command.h and
krl/KR_C4/ros_rsi_ethernet.xml):

- the controller sends, every RSI cycle (4 ms), `<Rob TYPE="KUKA">` with RIst / RSol
  (Cartesian actual / setpoint, X Y Z A B C), AIPos (axis actual positions A1..A6, degrees),
  ASPos (axis setpoint positions, degrees), Delay D (the late replies it counted) and IPOC
  (the cycle's timestamp);
- the ROS side answers each with `<Sen Type="ImFree">` holding AK A1..A6 (the axis
  corrections, degrees, relative to the setpoint at RSI start) and the IPOC it answers.
Datagrams are at most 1024 bytes (the interface's buffer).
"""
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass

MAX_DATAGRAM = 1024
AXES = ("A1", "A2", "A3", "A4", "A5", "A6")
CARTESIAN = ("X", "Y", "Z", "A", "B", "C")
SEN_TYPE = "ImFree"             # ros_rsi_ethernet.xml SENTYPE
DEFAULT_PORT = 49152            # ros_rsi_ethernet.xml PORT


class RsiMessageError(ValueError):
    """A datagram that is not the RSI XML expected; the message names what is wrong."""


@dataclass
class RobState:
    """One `<Rob>` datagram: axis positions in degrees."""
    ipoc: int
    actual: tuple                  # AIPos A1..A6
    setpoint: tuple                # ASPos A1..A6
    delay: int = 0                 # Delay D: late replies counted by the controller
    cartesian: tuple = (0.0,) * 6  # RIst


def _floats(el, names, where):
    if el is None:
        raise RsiMessageError(f"no <{where}> element")
    out = []
    for n in names:
        v = el.get(n)
        if v is None:
            raise RsiMessageError(f"<{where}> has no attribute {n}")
        try:
            x = float(v)
        except ValueError:
            raise RsiMessageError(f"<{where}> {n}={v!r} is not a number") from None
        if not math.isfinite(x):
            raise RsiMessageError(f"<{where}> {n}={v!r} is not finite")
        out.append(x)
    return tuple(out)


def _ipoc(root, where):
    el = root.find("IPOC")
    if el is None or el.text is None:
        raise RsiMessageError(f"<{where}> has no IPOC")
    try:
        value = int(el.text.strip())
    except ValueError:
        raise RsiMessageError(f"<{where}> IPOC {el.text!r} is not an integer") from None
    if value < 0:
        raise RsiMessageError(f"<{where}> IPOC {value} is negative")
    return value


def _root(data, tag):
    if len(data) > MAX_DATAGRAM:
        raise RsiMessageError(f"{len(data)} bytes; an RSI datagram has at most {MAX_DATAGRAM}")
    if b"<!DOCTYPE" in data or b"<!ENTITY" in data:
        raise RsiMessageError("a DOCTYPE or ENTITY declaration is not RSI XML")
    try:
        root = ET.fromstring(data)
    except ET.ParseError as exc:
        raise RsiMessageError(f"not well-formed XML ({exc})") from None
    if root.tag != tag:
        raise RsiMessageError(f"root element <{root.tag}>, expected <{tag}>")
    return root


def parse_rob(data):
    """RobState from a controller datagram (bytes)."""
    root = _root(data, "Rob")
    delay_el = root.find("Delay")
    delay = 0
    if delay_el is not None:
        try:
            delay = int(float(delay_el.get("D", "0")))
        except ValueError:
            raise RsiMessageError(f"<Delay> D={delay_el.get('D')!r} is not a number") from None
    rist = root.find("RIst")
    cart = _floats(rist, CARTESIAN, "RIst") if rist is not None else (0.0,) * 6
    return RobState(_ipoc(root, "Rob"), _floats(root.find("AIPos"), AXES, "AIPos"),
                    _floats(root.find("ASPos"), AXES, "ASPos"), delay, cart)


def pack_rob(state):
    root = ET.Element("Rob", {"TYPE": "KUKA"})
    ET.SubElement(root, "RIst", {k: f"{v:.4f}" for k, v in zip(CARTESIAN, state.cartesian)})
    ET.SubElement(root, "RSol", {k: f"{v:.4f}" for k, v in zip(CARTESIAN, state.cartesian)})
    ET.SubElement(root, "AIPos", {k: f"{v:.6f}" for k, v in zip(AXES, state.actual)})
    ET.SubElement(root, "ASPos", {k: f"{v:.6f}" for k, v in zip(AXES, state.setpoint)})
    ET.SubElement(root, "Delay", {"D": str(int(state.delay))})
    ET.SubElement(root, "IPOC").text = str(int(state.ipoc))
    return ET.tostring(root)


def pack_sen(corrections, ipoc, sen_type=SEN_TYPE):
    """The reply: AK corrections (degrees, A1..A6) for the cycle `ipoc`."""
    if len(corrections) != len(AXES):
        raise ValueError(f"{len(corrections)} corrections; RSI takes {len(AXES)}")
    root = ET.Element("Sen", {"Type": sen_type})
    ET.SubElement(root, "AK", {k: f"{float(v):.6f}" for k, v in zip(AXES, corrections)})
    ET.SubElement(root, "IPOC").text = str(int(ipoc))
    return ET.tostring(root)


def parse_sen(data):
    """(corrections degrees, ipoc) from a reply datagram."""
    root = _root(data, "Sen")
    return _floats(root.find("AK"), AXES, "AK"), _ipoc(root, "Sen")
