# Source this file: it puts the venv and the built workspace into the current shell.
#   source scripts/env.sh
_lfd_repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
export LFD_REPO="$_lfd_repo"
_lfd_venv="${LFD_VENV:-$_lfd_repo/.venv}"
if [ ! -f "$_lfd_repo/catkin_ws/devel/setup.bash" ] || [ ! -x "$_lfd_venv/bin/python" ]; then
  echo "scripts/env.sh: not set up yet; run scripts/setup.sh first" >&2
  return 1 2>/dev/null || exit 1
fi
# setup.bash reads unset variables; relax -u while sourcing it
case $- in *u*) _lfd_had_u=1; set +u ;; *) _lfd_had_u=0 ;; esac
# shellcheck disable=SC1091
source "$_lfd_venv/bin/activate"
# shellcheck disable=SC1091
source "$_lfd_repo/catkin_ws/devel/setup.bash"
[ "$_lfd_had_u" = 1 ] && set -u
# the robot cells are a plain ROS package found through ROS_PACKAGE_PATH
case ":$ROS_PACKAGE_PATH:" in
  *":$_lfd_repo/robots:"*) ;;
  *) export ROS_PACKAGE_PATH="$_lfd_repo/robots:$ROS_PACKAGE_PATH" ;;
esac
export ROS_PYTHON_VERSION=3
unset _lfd_repo _lfd_venv _lfd_had_u
