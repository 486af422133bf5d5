"""The cell manager's process side (no rospy here): a library cell's parameters set in its
namespace /NAME and its nodes started there with rosrun (lfd_demo.processes.Node, each in
its own process group and stopped with the manager), as the demo starts a cell:

    scene_server_node (~scene_file: the manager's, if any), scene_follower_node,
    kinematics_node, task_planner_node (~grasp_data: the cell's), control_server_node
    (the simulated controller, or the named real one: ~backend simple_message with the
    cell's protocol at its address), robot_state_publisher (tf in /NAME/tf) when installed.

A cell is ready when its services answer (get_planning_scene, scene_follower_node/ready,
compute_ik, compute_motion_plan_from_task, joint_path_command); `start` waits for that
within `start_timeout` and otherwise stops what it started and says which node failed.
Parameters are set and removed through the callables given (rospy's in the node)."""
import os
import subprocess
import threading
import time
import xmlrpc.client
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from lfd_demo.processes import Node, stop_all

from .library import SIMULATED, CellLibraryError, CellRequest

READY_SERVICES = (("scene_server_node", "get_planning_scene"), ("scene_follower_node", "scene_follower_node/ready"),
                  ("kinematics_node", "compute_ik"), ("task_planner_node", "compute_motion_plan_from_task"),
                  ("control_server_node", "joint_path_command"))


class Master:
    """The running master the manager registers with (what Node needs of a RosMaster)."""

    def __init__(self, uri, log_dir):
        self.uri = uri
        self.log_dir = Path(log_dir)
        self.log_dir.mkdir(parents=True, exist_ok=True)

    def env(self, base=None):
        env = dict(os.environ if base is None else base)
        env["ROS_MASTER_URI"] = self.uri
        return env

    def has_param(self, name):
        code, _, value = xmlrpc.client.ServerProxy(self.uri).hasParam("/cell_manager", name)
        return code == 1 and bool(value)

    def lookup_service(self, name):
        code, _, uri = xmlrpc.client.ServerProxy(self.uri).lookupService("/cell_manager", name)
        return uri if code == 1 else None


@dataclass
class RunningCell:
    cell: object                          # library.LibraryCell
    nodes: list = field(default_factory=list)
    state: str = "starting"               # starting | running | failed | stopped
    message: str = ""
    seconds: float = 0.0


def _has_package(name):
    try:
        return subprocess.run(["rospack", "find", name], capture_output=True, timeout=20).returncode == 0
    except (OSError, subprocess.TimeoutExpired):
        return False


class CellManager:
    def __init__(self, library, master, set_param, delete_param, scene_file="", start_timeout=180.0, log=print):
        self.library, self.master = library, master
        self.set_param, self.delete_param = set_param, delete_param
        self.scene_file = scene_file
        self.start_timeout = start_timeout
        self.log = log
        self.running = {}                 # name -> RunningCell
        self.lock = threading.RLock()
        self.state_publisher = _has_package("robot_state_publisher")
        # the cells are packages NAME_cell of the library: found by this process and its nodes
        os.environ["ROS_PACKAGE_PATH"] = library.package_path()

    # ------------------------------------------------------------------ one cell's nodes
    def parameters(self, cell):
        files = cell.files
        params = files.parameters()
        limits = files.config / "joint_limits.yaml"
        if limits.is_file():                 # where MoveIt loads it; the planner reads it there
            params["robot_description_planning"] = yaml.safe_load(limits.read_text())
        address = cell.settings.get("controller_address") or ""
        if address and params.get("controller_protocol") == "kuka_rsi":
            params.setdefault("rsi", {})["listen_address"] = address
        return params

    def node_specs(self, cell):
        ns = f"__ns:={cell.namespace}"
        address = cell.settings.get("controller_address") or ""
        if address:
            control = [ns, "_backend:=simple_message", f"_protocol:={cell.protocol}", f"_robot_ip:={address}"]
        else:
            control = [ns, "_backend:=simulated"]
        specs = [("lfd_scene_sync", "scene_server_node", [ns] + ([f"_scene_file:={self.scene_file}"]
                                                               if self.scene_file else [])),
                 ("lfd_scene_sync", "scene_follower_node", [ns]),
                 ("lfd_task_planner", "kinematics_node", [ns]),
                 ("lfd_task_planner", "task_planner_node", [ns, f"_grasp_data:={cell.files.grasp_data}"]),
                 ("lfd_robot_control", "control_server_node", control)]
        if self.state_publisher:
            specs.append(("robot_state_publisher", "robot_state_publisher",
                          [ns, f"/tf:={cell.namespace}/tf", f"/tf_static:={cell.namespace}/tf_static"]))
        return specs

    def start(self, cell):
        """Set the cell's parameters, start its nodes, wait until they serve; a RunningCell
        (state running, or failed with the reason; a failed cell's nodes are stopped)."""
        t0 = time.perf_counter()
        run = RunningCell(cell)
        with self.lock:
            if cell.name in self.running and self.running[cell.name].state in ("starting", "running"):
                raise CellLibraryError(f"cell '{cell.name}' is already running in {cell.namespace}")
            self.running[cell.name] = run
        env = {"ROS_PACKAGE_PATH": self.library.package_path()}
        try:
            for key, value in self.parameters(cell).items():
                self.set_param(f"{cell.namespace}/{key}", value)
            for pkg, exe, args in self.node_specs(cell):
                run.nodes.append(Node(self.master, pkg, exe, args, name=f"{exe}_{cell.name}", env=env).start())
            deadline = time.monotonic() + self.start_timeout
            by_exe = {n.executable: n for n in run.nodes}
            for exe, service in READY_SERVICES:
                by_exe[exe].wait_for_service(f"{cell.namespace}/{service}", max(1.0, deadline - time.monotonic()))
        except Exception as exc:  # noqa: BLE001 - a node died or timed out, a parameter failed
            self._stop_nodes(run)
            self._delete_params(cell)
            run.state = "failed"
            run.message = self._why(exc)
            run.seconds = time.perf_counter() - t0
            self.log(f"cell {cell.name}: failed to start: {run.message}")
            return run
        run.state, run.seconds = "running", time.perf_counter() - t0
        run.message = (f"{len(run.nodes)} nodes in {cell.namespace} ({cell.controller} controller) ready in "
                       f"{run.seconds:.1f} s")
        self.log(f"cell {cell.name}: {run.message}")
        return run

    @staticmethod
    def _why(exc):
        lines = [line for line in str(exc).splitlines() if line.strip()]
        head = lines[0] if lines else type(exc).__name__
        errors = [line for line in lines[1:] if "Error" in line or "[ERROR]" in line or "refused" in line]
        return " ".join((head + (f" ({errors[-1].strip()})" if errors else "")).split())[:600]

    def _stop_nodes(self, run):
        stop_all(run.nodes)
        run.state = "stopped"

    def _delete_params(self, cell):
        try:
            self.delete_param(cell.namespace)
        except Exception:  # noqa: BLE001 - nothing was set
            pass

    def stop(self, name):
        with self.lock:
            run = self.running.pop(name, None)
        if run is not None:
            self._stop_nodes(run)
            self._delete_params(run.cell)
        return run

    # ---------------------------------------------------------------------- the services
    def add(self, request: CellRequest):
        """Generate the cell into the library and start it. (RunningCell, CellReport); a cell
        whose nodes do not come up is taken out of the library again (CellLibraryError)."""
        if request.name in self.running:
            raise CellLibraryError(f"cell '{request.name}' is already running in /{request.name}: remove it first "
                                   f"(remove_robot_cell) or choose another name")
        if self.library.get(request.name) is None and self.master.has_param(f"/{request.name}/robot_description"):
            raise CellLibraryError(f"the namespace /{request.name} is in use (it has a robot_description, not of this "
                                   f"manager's library): choose another name")
        cell, report = self.library.add(request)
        run = self.start(cell)
        if run.state != "running":
            with self.lock:
                self.running.pop(cell.name, None)
            self.library.remove(cell.name)
            raise CellLibraryError(f"cell '{cell.name}' was made but its nodes did not start, so it is not kept: "
                                   f"{run.message}")
        return run, report

    def remove(self, name):
        cell = self.library.get(name)
        if cell is None:
            known = ", ".join(c.name for c in self.library.cells()) or "none"
            raise CellLibraryError(f"no cell '{name}' in the library {self.library.folder} (cells: {known})")
        self.stop(name)
        self.library.remove(name)
        return cell

    def cells(self):
        """[(LibraryCell, RunningCell or None)] of the library."""
        with self.lock:
            running = dict(self.running)
        return [(c, running.get(c.name)) for c in self.library.cells()]

    def restore(self):
        """Start every cell of the library (what the manager does when it starts)."""
        return [self.start(cell) for cell in self.library.cells() if cell.name not in self.running]

    def shutdown(self):
        with self.lock:
            runs = list(self.running.values())
            self.running.clear()
        stop_all([n for r in runs for n in r.nodes])


def state_text(run):
    if run is None:
        return "stopped"
    return run.state if run.state != "failed" else f"failed: {run.message}"


__all__ = ["CellManager", "Master", "RunningCell", "SIMULATED", "state_text"]
