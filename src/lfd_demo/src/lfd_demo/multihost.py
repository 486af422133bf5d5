"""The demo across three hosts (see lfd_demo.hosts for who runs where): run in host A, it
starts the rosmaster on A's address, the planning nodes on host B and the robot nodes on
host C (each with its own ROS_IP or ROS_HOSTNAME), checks from the master that every
node's URI names its host, then runs the demo's flow: the recorder over the TCP bridge on
A (A's address, with a token) uploads the workcell and records and plans on B, and the
demo's node on A executes on C and checks where the boxes ended.

scripts/demo_hosts.sh makes the hosts (Linux network namespaces) and calls this:
  python -m lfd_demo.multihost --host A:NETNS:10.213.0.1 --host B:NETNS:10.213.0.2 \\
      --host C:NETNS:10.213.0.3 [--robots gp8] [--report DIR] [--controller simple_message]

--robots takes what the local demo takes (lfd_demo.demo.cells_from): a cell of lfd_robots, a
generated cell by name on ROS_PACKAGE_PATH (the package NAME_cell), a folder or a package://
URI; each is planned from its SRDF's chain as in the local demo.
"""
import argparse
import sys

from . import demo
from .hosts import Host, Hosts
from .usecase import CELLS, REPO


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--host", action="append", required=True, metavar="LETTER:NETNS:IP[:HOSTNAME]",
                        help="host A, B or C: its network namespace (empty: this one), address and, "
                             "to announce nodes by name (ROS_HOSTNAME), its host name")
    parser.add_argument("--token", default=None, help="the bridge's ~token (default: a random one)")
    parser.add_argument("--robots", default=",".join(CELLS), help=demo.ROBOTS_HELP)
    parser.add_argument("--keep", action="store_true", help="keep everything running for inspection")
    parser.add_argument("--report", default=str(REPO / "reports/demo_hosts"),
                        help="report folder (default reports/demo_hosts)")
    parser.add_argument("--controller", choices=("simulated", "simple_message"), default="simulated")
    args = parser.parse_args(argv)
    try:
        hosts = Hosts([Host.parse(h) for h in args.host], token=args.token)
    except ValueError as exc:
        parser.error(str(exc))
    from lfd_task_planner.description.cell import CellError
    try:
        cells = demo.cells_from(args.robots)
    except CellError as exc:
        parser.error(f"--robots: {exc}")
    reason = hosts.check_here()
    if reason:
        demo.progress(f"FAILED: {reason}")
        return 1
    return demo.run(cells, args.keep, args.report, args.controller, hosts=hosts)


if __name__ == "__main__":
    sys.exit(main())
