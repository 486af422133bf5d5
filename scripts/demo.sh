#!/usr/bin/env bash
# The demo command: set up what is missing, then run the demo (args go to the demo).
# --hosts netns: the same demo across three hosts made with network namespaces
# (scripts/demo_hosts.sh, docs/multihost.md); --hosts local (default): on this machine.
# --web: also start each cell's web twin, print its URL and stay up (docs/web_twin.md).
# --add-robot XACRO|URDF: also add that robot through the cell manager, as a recorder would
# (URDF text and meshes over the operator bridge), and run the use case on it (src/lfd_cells).
set -euo pipefail
REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
hosts=local
args=()
while [ $# -gt 0 ]; do
  case "$1" in
    --hosts) hosts="${2:?--hosts needs local or netns}"; shift ;;
    --hosts=*) hosts="${1#--hosts=}" ;;
    *) args+=("$1") ;;
  esac
  shift
done
case "$hosts" in
  netns) exec bash "$REPO/scripts/demo_hosts.sh" "${args[@]}" ;;
  local) ;;
  *) echo "demo.sh: --hosts takes local or netns, not '$hosts'" >&2; exit 2 ;;
esac
"$REPO/scripts/setup.sh"
_caller_package_path="${ROS_PACKAGE_PATH:-}"
# shellcheck disable=SC1091
source "$REPO/scripts/env.sh"
# catkin's setup.bash resets ROS_PACKAGE_PATH: keep the caller's folders too (support packages,
# generated cells for --robots), each once
ROS_PACKAGE_PATH="$(printf '%s' "$ROS_PACKAGE_PATH:$_caller_package_path" | tr ':' '\n' | awk 'NF && !seen[$0]++' | paste -sd:)"
export ROS_PACKAGE_PATH
exec python -m lfd_demo.demo "${args[@]}"
