"""Where the demo's processes run: all on this machine (`LOCAL`, the default), or spread
over hosts (`Hosts`): host A runs the rosmaster, the TCP bridge with the recording service
and the demo itself (the recorder client and the node that asks for execution), host B
the planning side (scene server, kinematics, task planner), host C the robot side
(control server, its simulated controller, robot_state_publisher).

scripts/demo_hosts.sh makes the three hosts with Linux network namespaces and runs
`python -m lfd_demo.multihost` in host A; on real machines the same split is made by
hand (docs/multihost.md).
"""
import ipaddress
import json
import secrets
import socket
import subprocess
import xmlrpc.client
from dataclasses import dataclass
from urllib.parse import urlparse

from .processes import Node, host_env

#: host of each executable the demo starts (the demo process and the rosmaster: A)
ROLES = {
    "tcp_bridge_node": "A",
    "scene_server_node": "B",
    "scene_follower_node": "B",
    "kinematics_node": "B",
    "task_planner_node": "B",
    "control_server_node": "C",
    "sim_controller_node": "C",
    "robot_state_publisher": "C",
}


class Local:
    """Everything on this machine, on 127.0.0.1 (the demo as it always ran)."""

    master_host = None
    bridge_ip = "127.0.0.1"
    token = None
    distributed = False

    def node(self, master, package, executable, args, name):
        return Node(master, package, executable, args, name=name)

    def bridge_args(self):
        return []

    def where(self, executable):
        return ""

    def shell_prefix(self):
        return ""


LOCAL = Local()


@dataclass
class Host:
    """One host: its letter (A, B, C), its network namespace (None: this process's) and
    its address; `hostname` set: nodes announce themselves by name (ROS_HOSTNAME),
    else by address (ROS_IP)."""
    letter: str
    netns: str
    ip: str
    hostname: str = None

    @property
    def ros_host(self):
        """What the host's nodes put into their URIs."""
        return self.hostname or self.ip

    def env(self):
        return host_env(self.ros_host)

    def prefix(self):
        return ["ip", "netns", "exec", self.netns] if self.netns else []

    def describe(self):
        name = f"ROS_HOSTNAME={self.hostname} ({self.ip})" if self.hostname else f"ROS_IP={self.ip}"
        return f"host {self.letter} [{name}" + (f", netns {self.netns}]" if self.netns else "]")

    @classmethod
    def parse(cls, text):
        """LETTER:NETNS:IP[:HOSTNAME] (NETNS may be empty: this process's namespace)."""
        parts = text.split(":")
        if len(parts) not in (3, 4) or parts[0] not in "ABC" or len(parts[0]) != 1:
            raise ValueError(f"--host {text!r}: expected LETTER:NETNS:IP[:HOSTNAME], LETTER one of A, B, C")
        ipaddress.ip_address(parts[2])
        return cls(parts[0], parts[1] or None, parts[2], (parts[3] if len(parts) == 4 else None) or None)


class Hosts:
    """The demo on hosts A, B and C (see ROLES). The bridge listens on A's address (a
    non-loopback bind through the private ~tcp_ip) and asks for a token."""

    distributed = True

    def __init__(self, hosts, token=None):
        self.hosts = {h.letter: h for h in hosts}
        missing = set("ABC") - set(self.hosts)
        if missing:
            raise ValueError(f"hosts {sorted(missing)} missing")
        self.token = token or secrets.token_hex(16)

    @property
    def master_host(self):
        return self.hosts["A"].ros_host

    @property
    def bridge_ip(self):
        return self.hosts["A"].ip

    def host_of(self, executable):
        return self.hosts[ROLES.get(executable, "A")]

    def node(self, master, package, executable, args, name):
        host = self.host_of(executable)
        return Node(master, package, executable, args, name=name, prefix=host.prefix(), env=host.env())

    def bridge_args(self):
        return [f"_tcp_ip:={self.bridge_ip}", f"_token:={self.token}"]

    def where(self, executable):
        return f" on host {self.host_of(executable).letter}"

    def shell_prefix(self):
        a = self.hosts["A"]
        env = " ".join(f"{k}={v}" for k, v in a.env().items() if v is not None)
        return (f"ip netns exec {a.netns} " if a.netns else "") + f"env {env} "

    def check_here(self):
        """This process must run on host A (the rosmaster's and the bridge's address is one of
        its own); returns a reason when it does not."""
        try:
            with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
                s.bind((self.hosts["A"].ip, 0))
        except OSError as exc:
            return (f"host A's address {self.hosts['A'].ip} is not on this machine ({exc}): "
                    f"run this inside host A (ip netns exec {self.hosts['A'].netns or '<netns of A>'} ...)")
        return None

    def graph(self, master_uri):
        """Every node registered with the master: (name, URI, letter of the host its URI
        names or None, letter expected)."""
        master = xmlrpc.client.ServerProxy(master_uri)
        code, _, state = master.getSystemState("/lfd_demo_hosts")
        if code != 1:
            raise RuntimeError(f"getSystemState failed: {state}")
        names = sorted({n for section in state for _, nodes in section for n in nodes})
        by_name = {}
        for h in self.hosts.values():
            by_name[h.ip] = h.letter
            if h.hostname:
                by_name[h.hostname] = h.letter
        rows = []
        for name in names:
            code, _, uri = master.lookupNode("/lfd_demo_hosts", name)
            if code != 1:
                continue
            host = urlparse(uri).hostname
            expected = ROLES.get(name.rsplit("/", 1)[-1], "A")
            rows.append((name, uri, by_name.get(host), expected))
        return rows

    def traffic(self):
        """(letter, interface, bytes received, bytes sent) of each host's interface to the
        others, from the kernel's counters (None where they cannot be read)."""
        out = []
        for h in self.hosts.values():
            cmd = ["ip", "-j", "-s"] + (["-n", h.netns] if h.netns else []) + ["addr", "show", "to", h.ip]
            try:
                dev = json.loads(subprocess.run(cmd, capture_output=True, text=True, timeout=10).stdout)[0]["ifname"]
                link = ["ip", "-j", "-s"] + (["-n", h.netns] if h.netns else []) + ["link", "show", "dev", dev]
                stats = json.loads(subprocess.run(link, capture_output=True, text=True, timeout=10).stdout)[0]
                out.append((h.letter, dev, stats["stats64"]["rx"]["bytes"], stats["stats64"]["tx"]["bytes"]))
            except (OSError, ValueError, KeyError, IndexError, subprocess.SubprocessError):
                out.append((h.letter, None, None, None))
        return out
