"""The demo's --add-robot FILE (issue 27): a robot added as the recorder would add it, with
no generate_cell and no node started by hand. The demo starts the cell manager
(lfd_cells cell_manager_node, its library in the report folder) and a TCP bridge with the
operator profile at the root; a ROS-TCP-Connector client sends the robot there as a Unity
recorder holds it (FILE expanded to URDF text, each mesh it names as bytes) with
add_robot_cell; the manager generates the cell and starts its nodes in /NAME. The demo then
starts the cell's recorder bridge in /NAME (recording services, as for every cell) and plans
and executes the use case on it beside the other cells."""
import re
import time
from pathlib import Path

from .processes import free_port

MANAGER_SERVICES = ("/add_robot_cell", "/list_robot_cells", "/remove_robot_cell")


def cell_name(path, taken):
    """A cell name from the file's name (kr6r900sixx.xacro -> kr6r900sixx)."""
    stem = re.sub(r"(_macro)?(\.urdf)?(\.xacro)?$", "", Path(path).name)
    name = re.sub(r"[^A-Za-z0-9_]", "_", stem) or "robot"
    if not name[0].isalpha():
        name = "r" + name
    base, i = name, 2
    while name in taken:
        name, i = f"{base}_{i}", i + 1
    return name


def robot_upload(path):
    """(URDF text, [lfd_msgs/CellFile]) of a xacro or URDF file as a recorder holds it; the
    meshes are read where ROS_PACKAGE_PATH finds them (the caller's support packages)."""
    from lfd_msgs.msg import CellFile
    from lfd_task_planner.description.model import expand_xacro, resolve_uri, RobotModelError
    path = Path(path)
    urdf = path.read_text() if path.suffix == ".urdf" else expand_xacro(path)
    files = []
    for uri in sorted(set(re.findall(r'<mesh\b[^>]*\bfilename\s*=\s*"([^"]+)"', urdf))):
        try:
            files.append(CellFile(uri, Path(resolve_uri(uri)).read_bytes()))
        except (OSError, RobotModelError) as exc:
            raise ValueError(f"--add-robot {path}: mesh {uri} cannot be read here ({exc}): put its support package "
                             f"on ROS_PACKAGE_PATH") from None
    return urdf, files


class CellManagerStack:
    """cell_manager_node and the operator's TCP bridge at the root."""

    def __init__(self, master, log_dir, library, hosts, scene_file):
        self.master, self.hosts = master, hosts
        self.library = Path(library)
        self.port = free_port()
        self.nodes = [
            hosts.node(master, "lfd_cells", "cell_manager_node",
                       [f"_library:={self.library}", f"_scene_file:={scene_file}"], name="cell_manager").start(),
            hosts.node(master, "lfd_bridge", "tcp_bridge_node",
                       ["__name:=operator_bridge", f"_tcp_port:={self.port}", "_profile:=operator",
                        "_recording_services:=false", "_service_timeout:=300"] + hosts.bridge_args(),
                       name="operator_bridge").start()]
        self.nodes[0].wait_for_service("/cell_manager/ready", timeout=300)
        self.nodes[1].wait_for_service("/operator_bridge/ready", timeout=60)

    def add(self, name, path, progress):
        """add_robot_cell over the operator bridge; the response."""
        from lfd_bridge.client import ConnectorClient
        from lfd_msgs.srv import AddRobotCellRequest
        urdf, meshes = robot_upload(path)
        size = len(urdf) + sum(len(m.data) for m in meshes)
        progress(f"/{name}: sending {Path(path).name} to the cell manager over the operator bridge as a recorder "
                 f"would: URDF text ({len(urdf)} characters) and {len(meshes)} meshes ({size / 1e6:.1f} MB)")
        t0 = time.perf_counter()
        with ConnectorClient(host=self.hosts.bridge_ip, port=self.port, token=self.hosts.token, timeout=30) as c:
            res = c.call("/add_robot_cell", "lfd_msgs/AddRobotCell",
                         AddRobotCellRequest(name=name, urdf=urdf, meshes=meshes), timeout=300)
        return res, time.perf_counter() - t0
