#!/usr/bin/env bash
# The demo across three hosts made with Linux network namespaces (docs/multihost.md):
#   host A  rosmaster, TCP bridge with the recording service, the recorder client and the
#           node that asks for execution (the demo itself)
#   host B  scene server, kinematics, task planner
#   host C  control server, simulated controller, robot_state_publisher
# each with its own address on a private /24 (default 10.213.0.0/24: A .1, B .2, C .3),
# linked by veth pairs to a Linux bridge in a fourth namespace (the "switch"), so nothing
# is added to this machine's own network. Everything is removed on exit, also on failure,
# Ctrl-C or SIGTERM.
#
#   scripts/demo_hosts.sh [--hostnames] [--subnet 10.213.0] [demo options]
#   scripts/demo_hosts.sh --check        exit 0 when this machine can run it, else 77 and why
#   scripts/demo_hosts.sh --clean        remove what killed runs (SIGKILL) left behind
#
# --hostnames: nodes announce themselves by name (ROS_HOSTNAME=lfd-host-a ...), resolved
# through a hosts file per namespace (/etc/netns/<ns>/hosts, which `ip netns exec` mounts
# over /etc/hosts); default: by address (ROS_IP). Demo options: --robots, --report,
# --controller, --keep, --token (see python -m lfd_demo.multihost --help); --robots takes
# what the local demo takes (names, also of cells on the caller's ROS_PACKAGE_PATH, which is
# kept; folders; package:// URIs). Needs root (network namespaces) and iproute2.
set -euo pipefail
REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
PREFIX=lfd-demo          # namespaces: lfd-demo-<pid>-<random>-{sw,a,b,c}

say() { printf '[hosts] %s\n' "$*"; }

subnet=10.213.0
hostnames=0
mode=run
demo_args=()
while [ $# -gt 0 ]; do
  case "$1" in
    --hostnames) hostnames=1 ;;
    --subnet) subnet="${2:?--subnet needs a value like 10.213.0}"; shift ;;
    --subnet=*) subnet="${1#--subnet=}" ;;
    --check) mode=check ;;
    --clean) mode=clean ;;
    -h|--help) sed -n '2,21p' "${BASH_SOURCE[0]}" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) demo_args+=("$1") ;;
  esac
  shift
done
if ! [[ "$subnet" =~ ^[0-9]{1,3}\.[0-9]{1,3}\.[0-9]{1,3}$ ]]; then
  echo "demo_hosts: --subnet takes the first three numbers of a /24, e.g. 10.213.0" >&2
  exit 2
fi

# Why this machine cannot run it (empty: it can).
cannot_run() {
  if [ "$(id -u)" != 0 ]; then echo "needs root for network namespaces (uid $(id -u))"; return; fi
  if ! command -v ip >/dev/null 2>&1; then echo "the ip command (iproute2) is not installed"; return; fi
  local probe="$PREFIX-probe-$$" err
  if ! err="$(ip netns add "$probe" 2>&1)"; then echo "ip netns add failed: $err"; return; fi
  if ! err="$( { ip -n "$probe" link add br0 type bridge &&
                 ip -n "$probe" link add v0 type veth peer name v1 &&
                 ip netns exec "$probe" true; } 2>&1)"; then
    ip netns del "$probe" 2>/dev/null || true
    echo "bridge or veth links not available in a network namespace: $err"
    return
  fi
  ip netns del "$probe" 2>/dev/null || true
}

# Namespaces of earlier runs whose script is gone (a run killed with SIGKILL cannot clean up).
clean_stale() {
  local ns pid p
  for ns in $(ip netns list 2>/dev/null | awk '{print $1}' | grep "^$PREFIX-" || true); do
    pid="$(sed -E "s/^$PREFIX-([0-9]+)-.*/\1/" <<<"$ns")"
    [[ "$pid" =~ ^[0-9]+$ ]] || pid=0
    if [ "$pid" != 0 ] && kill -0 "$pid" 2>/dev/null; then continue; fi
    for p in $(ip netns pids "$ns" 2>/dev/null); do kill -KILL "$p" 2>/dev/null || true; done
    ip netns del "$ns" 2>/dev/null && say "removed stale namespace $ns"
    rm -rf "/etc/netns/$ns"
  done
}

if [ "$mode" = check ]; then
  reason="$(cannot_run)"
  if [ -n "$reason" ]; then echo "demo_hosts: cannot run here: $reason" >&2; exit 77; fi
  echo "demo_hosts: this machine can run the multi-host demo"
  exit 0
fi
reason="$(cannot_run)"
if [ -n "$reason" ]; then echo "demo_hosts: cannot run here: $reason" >&2; exit 77; fi
if [ "$mode" = clean ]; then clean_stale; exit 0; fi

"$REPO/scripts/setup.sh"
_caller_package_path="${ROS_PACKAGE_PATH:-}"
# shellcheck disable=SC1091
source "$REPO/scripts/env.sh"
# catkin's setup.bash resets ROS_PACKAGE_PATH: keep the caller's folders too (support packages,
# generated cells for --robots), each once, as demo.sh does
ROS_PACKAGE_PATH="$(printf '%s' "$ROS_PACKAGE_PATH:$_caller_package_path" | tr ':' '\n' | awk 'NF && !seen[$0]++' | paste -sd:)"
export ROS_PACKAGE_PATH
clean_stale

run_id="$PREFIX-$$-$(od -An -N3 -tx1 /dev/urandom | tr -d ' \n')"
NS_SW="$run_id-sw"
declare -A NS=([a]="$run_id-a" [b]="$run_id-b" [c]="$run_id-c")
declare -A IP=([a]="$subnet.1" [b]="$subnet.2" [c]="$subnet.3")
child=""

teardown() {
  local rc=$? ns p i
  trap - EXIT INT TERM
  if [ -n "$child" ] && kill -0 "$child" 2>/dev/null; then
    kill -INT "$child" 2>/dev/null || true            # the demo stops what it started
    for i in $(seq 1 300); do kill -0 "$child" 2>/dev/null || break; sleep 0.1; done
  fi
  for ns in "${NS[a]}" "${NS[b]}" "${NS[c]}" "$NS_SW"; do
    [ -e "/run/netns/$ns" ] || continue
    for p in $(ip netns pids "$ns" 2>/dev/null); do kill -TERM "$p" 2>/dev/null || true; done
    for i in $(seq 1 50); do [ -z "$(ip netns pids "$ns" 2>/dev/null)" ] && break; sleep 0.1; done
    for p in $(ip netns pids "$ns" 2>/dev/null); do kill -KILL "$p" 2>/dev/null || true; done
    ip netns del "$ns" 2>/dev/null || true
    rm -rf "/etc/netns/$ns"
  done
  say "removed namespaces $run_id-{a,b,c,sw} (links and bridge with them)"
  exit "$rc"
}
trap teardown EXIT
trap 'exit 130' INT
trap 'exit 143' TERM

say "making hosts A, B, C ($subnet.0/24) as network namespaces $run_id-{a,b,c}, bridge in $NS_SW"
ip netns add "$NS_SW"
ip -n "$NS_SW" link set lo up
ip -n "$NS_SW" link add br0 type bridge
ip -n "$NS_SW" link set br0 up
for h in a b c; do
  ip netns add "${NS[$h]}"
  ip -n "$NS_SW" link add name "port-$h" type veth peer name eth0 netns "${NS[$h]}"
  ip -n "$NS_SW" link set dev "port-$h" master br0 up
  ip -n "${NS[$h]}" link set lo up
  ip -n "${NS[$h]}" addr add "${IP[$h]}/24" dev eth0
  ip -n "${NS[$h]}" link set eth0 up
done
spec=()
for h in a b c; do
  H="${h^^}"
  if [ "$hostnames" = 1 ]; then
    mkdir -p "/etc/netns/${NS[$h]}"
    {
      printf '127.0.0.1\tlocalhost\n::1\tlocalhost\n'
      printf '%s\tlfd-host-a\n%s\tlfd-host-b\n%s\tlfd-host-c\n' "${IP[a]}" "${IP[b]}" "${IP[c]}"
    } >"/etc/netns/${NS[$h]}/hosts"
    spec+=(--host "$H:${NS[$h]}:${IP[$h]}:lfd-host-$h")
  else
    spec+=(--host "$H:${NS[$h]}:${IP[$h]}")
  fi
  say "host $H: ${IP[$h]}$([ "$hostnames" = 1 ] && echo " (lfd-host-$h)") in ${NS[$h]}"
done

rc=0
# job control: the demo runs in its own process group, so a Ctrl-C or SIGTERM reaches this
# script only, and teardown passes one SIGINT on (the demo then stops what it started)
set -m
ip netns exec "${NS[a]}" python -m lfd_demo.multihost "${spec[@]}" "${demo_args[@]}" &
child=$!
wait "$child" || rc=$?
child=""
exit "$rc"
