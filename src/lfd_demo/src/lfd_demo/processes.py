"""Process control for a ROS graph: a rosmaster on a free port and nodes started with
rosrun, each in its own process group so that stopping them never leaves orphans, and
each told by the kernel to stop when the process that started it dies (a killed demo or
a test that timed out leaves nothing running).

Used by the demo, the benchmarks and the pytest fixtures alike.
"""
import ctypes
import ipaddress
import os
import signal
import socket
import subprocess
import tempfile
import time
import xmlrpc.client
from pathlib import Path

DEFAULT_MASTER_PORT = 11311
_PR_SET_PDEATHSIG = 1
try:
    _LIBC = ctypes.CDLL(None, use_errno=True)
except OSError:                      # not Linux: children are still stopped by stop()
    _LIBC = None


def _stop_with_parent():
    """In the child before exec: SIGTERM when the parent dies (Linux prctl; kept across
    exec, and rosrun and `ip netns exec` exec their command)."""
    if _LIBC is not None:
        _LIBC.prctl(_PR_SET_PDEATHSIG, signal.SIGTERM)


def free_port(avoid=(DEFAULT_MASTER_PORT,)):
    """A TCP port that nothing listens on now (never the default master port)."""
    while True:
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
            s.bind(("127.0.0.1", 0))
            port = s.getsockname()[1]
        if port not in avoid:
            return port


def host_env(host):
    """ROS_IP or ROS_HOSTNAME (the other one removed: None) for a node that other hosts
    reach at `host`, an address or a name."""
    try:
        ipaddress.ip_address(host)
        return {"ROS_IP": host, "ROS_HOSTNAME": None}
    except ValueError:
        return {"ROS_HOSTNAME": host, "ROS_IP": None}


def apply_env(env, changes):
    """env updated by `changes`, where a value of None removes the variable."""
    for key, value in changes.items():
        if value is None:
            env.pop(key, None)
        else:
            env[key] = value
    return env


def _stop_process_group(proc, grace=5.0):
    """SIGINT (what rospy expects), then SIGTERM, then SIGKILL to the whole group."""
    if proc.poll() is not None:
        return
    for sig, wait in ((signal.SIGINT, grace), (signal.SIGTERM, 2.0), (signal.SIGKILL, 2.0)):
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            return
        try:
            proc.wait(timeout=wait)
            return
        except subprocess.TimeoutExpired:
            continue


def stop_all(items):
    """Stop many Nodes (or a RosMaster) at once: each stop runs in its own thread, so the
    grace periods overlap instead of adding up."""
    import threading
    threads = [threading.Thread(target=item.stop) for item in items]
    for t in threads:
        t.start()
    for t in threads:
        t.join()


class RosMaster:
    """A rosmaster process on its own port, with its own ROS_HOME for logs."""

    def __init__(self, port=None, log_dir=None, host=None):
        """`host`: the address (ROS_IP) or name (ROS_HOSTNAME) the master is reached at from
        other machines; None: 127.0.0.1 (or ROS_IP when set), this machine only."""
        self.port = port or free_port()
        self.host = host
        self.uri = f"http://{host or '127.0.0.1'}:{self.port}/"
        self.log_dir = Path(log_dir or tempfile.mkdtemp(prefix="lfd_ros_"))
        self.proc = None

    def env(self, base=None):
        env = dict(os.environ if base is None else base)
        env["ROS_MASTER_URI"] = self.uri
        env["ROS_HOME"] = str(self.log_dir)
        env["ROS_LOG_DIR"] = str(self.log_dir / "log")
        if self.host is None:
            env.setdefault("ROS_IP", "127.0.0.1")
            env.pop("ROS_HOSTNAME", None)
        else:
            apply_env(env, host_env(self.host))
        return env

    def start(self, timeout=20.0, attempts=5):
        """Start rosmaster and wait until it answers. A free port can be taken by another
        process (another test worker's master) before rosmaster binds it: a master that
        answers with another pid is not ours, so a new free port is tried."""
        for attempt in range(attempts):
            if self._start_once(timeout):
                return self
            if attempt + 1 < attempts and self.host is None:
                self.port = free_port()
                self.uri = f"http://127.0.0.1:{self.port}/"
        raise RuntimeError(f"rosmaster: port {self.port} is another master's ({attempts} tries)")

    def _start_once(self, timeout):
        log = open(self.log_dir / "rosmaster.log", "wb")
        self.proc = subprocess.Popen(["rosmaster", "--core", "-p", str(self.port)],
                                     env=self.env(), stdout=log, stderr=subprocess.STDOUT,
                                     start_new_session=True, preexec_fn=_stop_with_parent)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            pid = self._answering_pid()
            if pid == self.proc.pid:
                return True
            if pid is not None:                      # someone else's master on this port
                self.stop()
                return False
            if self.proc.poll() is not None:
                raise RuntimeError(f"rosmaster exited with {self.proc.returncode}; "
                                   f"see {self.log_dir / 'rosmaster.log'}")
            time.sleep(0.05)
        self.stop()
        raise RuntimeError(f"rosmaster on port {self.port} did not come up in {timeout} s")

    def _answering_pid(self):
        try:
            code, _, pid = xmlrpc.client.ServerProxy(self.uri).getPid("/harness")
            return int(pid) if code == 1 else None
        except OSError:
            return None

    def is_up(self):
        try:
            code, _, _ = xmlrpc.client.ServerProxy(self.uri).getSystemState("/harness")
            return code == 1
        except OSError:
            return False

    def lookup_service(self, name):
        """The service's rosrpc URI, or None when nobody offers it."""
        code, _, uri = xmlrpc.client.ServerProxy(self.uri).lookupService("/harness", name)
        return uri if code == 1 else None

    def stop(self):
        if self.proc is not None:
            _stop_process_group(self.proc)


class Node:
    """One `rosrun pkg executable args...` process in its own process group."""

    def __init__(self, master, package, executable, args=(), name=None, log_dir=None, prefix=(), env=None):
        """`prefix`: a command that runs rosrun (e.g. `ip netns exec B`); `env`: variables
        for this node (None removes one), e.g. its ROS_IP on another host."""
        self.master = master
        self.package, self.executable = package, executable
        self.args = list(args)
        self.name = name or executable
        self.log_path = Path(log_dir or master.log_dir) / f"{self.name}.{os.getpid()}.{id(self)}.log"
        self.prefix, self.env = list(prefix), dict(env or {})
        self.proc = None

    def start(self, extra_env=None):
        env = self.master.env()
        env["PYTHONUNBUFFERED"] = "1"
        apply_env(env, self.env)
        apply_env(env, extra_env or {})
        self._log = open(self.log_path, "wb")
        self.proc = subprocess.Popen([*self.prefix, "rosrun", self.package, self.executable, *self.args],
                                     env=env, stdout=self._log, stderr=subprocess.STDOUT,
                                     start_new_session=True, preexec_fn=_stop_with_parent)
        return self

    def wait_for_service(self, service, timeout=30.0):
        """Block until `service` is registered with the master; fail early if the node died."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise RuntimeError(f"{self.package}/{self.executable} exited with "
                                   f"{self.proc.returncode}:\n{self.log_text()}")
            if self.master.lookup_service(service):
                return
            time.sleep(0.05)
        raise TimeoutError(f"service {service} not up after {timeout} s:\n{self.log_text()}")

    def log_text(self, tail=4000):
        try:
            return self.log_path.read_text(errors="replace")[-tail:]
        except OSError:
            return ""

    def alive(self):
        return self.proc is not None and self.proc.poll() is None

    def stop(self):
        if self.proc is not None:
            _stop_process_group(self.proc)
            self._log.close()
