#!/usr/bin/env bash
# One idempotent set-up step: Debian's ROS 1 packages, the venv with the pinned PyPI
# dependencies, and the catkin build. Each part is skipped when its inputs are unchanged.
set -euo pipefail

REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="${LFD_VENV:-$REPO/.venv}"
STAMPS="$REPO/.setup-stamps"
mkdir -p "$STAMPS"

say() { printf '[setup] %s\n' "$*"; }

APT_PACKAGES=(
  # ROS 1 core, build tools and message generation
  ros-core-dev ros-core-python-dev catkin ros-message-generation ros-message-runtime
  python3-catkin-pkg python3-genmsg python3-genpy g++ cmake
  # client library and command-line tools
  python3-rospy rosbash python3-rosmaster python3-roslaunch python3-rosservice
  python3-rostopic python3-rosmsg python3-rosnode python3-rosparam python3-rospkg
  python3-actionlib python3-actionlib-msgs
  # common message packages
  python3-std-msgs python3-std-srvs python3-geometry-msgs python3-sensor-msgs python3-diagnostic-msgs
  python3-shape-msgs python3-trajectory-msgs python3-visualization-msgs
  libactionlib-msgs-dev libvisualization-msgs-dev
  # transforms, kinematics, robot model
  python3-tf2-ros python3-tf2-geometry-msgs libtf2-ros-dev python3-pykdl liburdfdom-tools
  ros-robot-state-publisher
  # visualisation and a virtual screen
  rviz xvfb
  # network namespaces for the multi-host demo (ip netns)
  iproute2
  # the web twin's browser test (headless Chromium through chromedriver) and its fonts;
  # roslibpy's WebSocket stack (the rosbridge tests' independent client)
  chromium chromium-driver fonts-liberation python3-autobahn python3-twisted python3-service-identity
  # Python base: venv, numerics, YAML, plots; cffi/cairo keep `pip check` clean
  python3-venv python3-dev python3-numpy python3-scipy python3-yaml python3-matplotlib
  python3-cffi python3-cairo
)

missing_apt() {
  local installed
  installed="$(dpkg-query -W -f='${Package} ${db:Status-Abbrev}\n' "${APT_PACKAGES[@]}" 2>/dev/null \
    | awk '$2 ~ /^ii/ {print $1}')"
  local p
  for p in "${APT_PACKAGES[@]}"; do
    grep -qx "$p" <<<"$installed" || echo "$p"
  done
}

as_root() {
  if [ "$(id -u)" = 0 ]; then "$@"; else sudo "$@"; fi
}

# 1. Debian packages
missing="$(missing_apt | tr '\n' ' ')"
if [ -n "${missing// /}" ]; then
  say "installing Debian packages: $missing"
  export DEBIAN_FRONTEND=noninteractive
  as_root apt-get update -qq
  # shellcheck disable=SC2086
  as_root apt-get install -y -qq --no-install-recommends $missing >/dev/null
fi

# 2. virtual environment over Debian's Python (rospy, PyKDL, numpy, scipy live there)
if [ -x "$VENV/bin/python" ] && ! grep -qx "include-system-site-packages = true" "$VENV/pyvenv.cfg" 2>/dev/null; then
  say "the venv $VENV does not see Debian's packages (rospy, PyKDL): making it again"
  rm -rf "$VENV"
  rm -f "$STAMPS/requirements"
fi
if [ ! -x "$VENV/bin/python" ]; then
  say "creating venv $VENV"
  /usr/bin/python3 -m venv --system-site-packages "$VENV"
fi
req_sum="$(sha256sum "$REPO/requirements.txt" | cut -d' ' -f1)"
if [ "$(cat "$STAMPS/requirements" 2>/dev/null)" != "$req_sum" ]; then
  say "installing pinned PyPI packages"
  "$VENV/bin/python" -m pip install -q --disable-pip-version-check -r "$REPO/requirements.txt" 2>&1 \
    | { grep -v "^WARNING: Location .* is ignored" || true; }
  echo "$req_sum" >"$STAMPS/requirements"
fi

# 3. catkin build; only build inputs matter (Python sources are used in place)
build_sum="$(cd "$REPO" && find -L src -maxdepth 3 \( -name package.xml -o -name CMakeLists.txt \
    -o -name setup.py -o -name '*.msg' -o -name '*.srv' -o -name '*.action' \) \
    -not -path src/CMakeLists.txt -print0 | sort -z | xargs -0 sha256sum | sha256sum | cut -d' ' -f1)"
if [ ! -f "$REPO/catkin_ws/devel/setup.bash" ] || [ "$(cat "$STAMPS/catkin" 2>/dev/null)" != "$build_sum" ]; then
  say "building catkin_ws"
  (
    cd "$REPO/catkin_ws"
    catkin_make -DPYTHON_EXECUTABLE="$VENV/bin/python" -DCATKIN_ENABLE_TESTING=OFF \
      -DCMAKE_BUILD_TYPE=Release -j2 >"$STAMPS/catkin_make.log" 2>&1 \
      || { tail -40 "$STAMPS/catkin_make.log"; exit 1; }
  )
  echo "$build_sum" >"$STAMPS/catkin"
fi

# 4. JavaScript of the web twin (src/lfd_bridge/web): pinned npm packages, checked against
#    their registry integrity, unpacked into the git-ignored vendor folder and served locally
THREE_VERSION=0.187.0
THREE_INTEGRITY="sha512-Qiu7R+Cmh8CstZsY1uJOSWnVlfo7ZtNLV7mF8Jltk3LB3AtDu9cRZlcnRKkAk8Y4z6KKw35z7Y7Urd7jWY8etA=="
VENDOR="$REPO/src/lfd_bridge/web/vendor"
if [ "$(cat "$VENDOR/three/.integrity" 2>/dev/null)" != "$THREE_INTEGRITY" ]; then
  say "fetching three@$THREE_VERSION from the npm registry"
  command -v npm >/dev/null || as_root apt-get install -y -qq --no-install-recommends npm >/dev/null
  tmp="$(mktemp -d)"
  (cd "$tmp" && npm pack "three@$THREE_VERSION" --silent --pack-destination "$tmp" >/dev/null)
  got="sha512-$(/usr/bin/python3 -c 'import base64, hashlib, sys
print(base64.b64encode(hashlib.sha512(open(sys.argv[1], "rb").read()).digest()).decode())' \
    "$tmp/three-$THREE_VERSION.tgz")"
  if [ "$got" != "$THREE_INTEGRITY" ]; then
    rm -rf "$tmp"
    echo "[setup] three-$THREE_VERSION.tgz: integrity $got, expected $THREE_INTEGRITY" >&2
    exit 1
  fi
  rm -rf "$VENDOR/three"
  mkdir -p "$VENDOR/three"
  tar xzf "$tmp/three-$THREE_VERSION.tgz" -C "$VENDOR/three" --strip-components=1 \
    package/LICENSE package/package.json package/build/three.module.js package/build/three.core.js \
    package/examples/jsm/controls package/examples/jsm/loaders package/examples/jsm/webxr
  rm -rf "$tmp"
  echo "$THREE_INTEGRITY" >"$VENDOR/three/.integrity"
fi
# 5. roslibjs for the tests (tests/test_rosapi.py runs it in node.js against the rosbridge
#    endpoint): roslib 1.4.1 and 2.1.0 from the npm registry into the git-ignored .cache/npm;
#    a failure (no registry) only makes those tests skip
for ROSLIB_VERSION in 1.4.1 2.1.0; do
  dir="$REPO/.cache/npm/roslib-$ROSLIB_VERSION"
  if ! grep -qs "\"version\": \"$ROSLIB_VERSION\"" "$dir/node_modules/roslib/package.json" \
      && command -v npm >/dev/null; then
    say "fetching roslib@$ROSLIB_VERSION (for the tests) from the npm registry"
    mkdir -p "$dir"
    [ -f "$dir/package.json" ] || echo '{"private": true}' >"$dir/package.json"
    (cd "$dir" && npm install --no-audit --no-fund --silent --cache "$REPO/.cache/npm/_cache" \
      "roslib@$ROSLIB_VERSION" >"$dir/install.log" 2>&1) \
      || echo "[setup] roslib@$ROSLIB_VERSION not installed (see $dir/install.log); its tests will skip" >&2
  fi
done
say "ready (source scripts/env.sh)"
