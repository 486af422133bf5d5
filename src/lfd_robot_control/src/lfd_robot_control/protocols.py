"""The controller protocols the control server can speak, by name: which back-end class,
which robots need it, the settings each one takes (so the node can read them as
parameters without knowing the classes), and which strict simulated controller plays the
controller side (`simulated/`, imported only when asked for)."""
import importlib
from dataclasses import dataclass

from .abb_rapid.client import AbbBackend
from .kuka_rsi.client import RsiBackend
from .motoros.client import MotomanBackend
from .ros_industrial.download import DownloadBackend
from .ros_industrial.streaming import SimpleMessageBackend

COMMON = ("host", "motion_port", "state_port", "byte_order", "float_width", "backoff_max",
          "reply_timeout", "state_timeout", "initial", "convention")


@dataclass(frozen=True)
class Protocol:
    name: str
    backend: type
    robots: str
    settings: tuple = ()            # keyword arguments of the back-end beyond COMMON
    controller: str = ""            # "module:Class" of its simulated controller, in lfd_robot_control.simulated

    def simulated_controller(self):
        """The simulated controller class of this protocol."""
        module, cls = self.controller.split(":")
        return getattr(importlib.import_module(f"lfd_robot_control.simulated.{module}"), cls)


PROTOCOLS = {p.name: p for p in (
    Protocol("ros_industrial", SimpleMessageBackend,
             "any controller running a generic ROS-Industrial streaming server (industrial_robot_client's "
             "motion_streaming_interface peer), e.g. Fanuc, Universal Robots ur_driver of old",
             controller="ros_industrial:SimController"),
    Protocol("ros_industrial_download", DownloadBackend,
             "a generic ROS-Industrial controller that takes whole trajectories "
             "(industrial_robot_client's motion_download_interface peer)",
             controller="ros_industrial:SimController"),
    Protocol("abb_rapid", AbbBackend, "ABB IRC5 with abb_driver's RAPID server (IRB 1600, IRB 2400, ...)",
             ("max_points", "path_tolerance", "long_trajectories", "j23_coupled"), "abb_rapid:AbbController"),
    Protocol("motoros", MotomanBackend, "Yaskawa Motoman YRC1000 / DX200 / DX100 / FS100 with MotoROS (GP8, ...)",
             ("robot_id", "busy_margin", "enable_timeout", "pulses_per_rad"), "motoros:MotorosController"),
    Protocol("kuka_rsi", RsiBackend, "KUKA KRC4 running kuka_rsi_hw_interface's RSI program (KR 6, KR 10, ...): "
             "XML over UDP, this side listens (rsi/listen_address, rsi/listen_port)", (),
             "kuka_rsi:KukaRsiController"),
)}


def make_backend(protocol, joints, **settings):
    """A connected-in-the-background back-end for `protocol`; settings that are None take
    the protocol's defaults. ValueError names what is wrong."""
    if protocol not in PROTOCOLS:
        raise ValueError(f"unknown controller protocol {protocol!r}; one of: {', '.join(PROTOCOLS)}")
    p = PROTOCOLS[protocol]
    allowed = set(COMMON) | set(p.settings)
    unknown = sorted(k for k, v in settings.items() if v is not None and k not in allowed)
    if unknown:
        raise ValueError(f"protocol {protocol} does not take {', '.join(unknown)}")
    return p.backend(joints, **{k: v for k, v in settings.items() if v is not None and k in allowed})
