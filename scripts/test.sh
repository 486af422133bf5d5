#!/usr/bin/env bash
# The test command: set up what is missing, then run every test (extra args go to pytest; a
# path among them runs only that). The suite runs in LFD_TEST_WORKERS worker processes
# (default 3 on this 2-core target: most tests wait for nodes and sockets, not for the CPU),
# each test file whole in one worker; LFD_TEST_WORKERS=0 runs it in this process.
set -euo pipefail
REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$REPO/scripts/setup.sh"
# shellcheck disable=SC1091
source "$REPO/scripts/env.sh"
cd "$REPO"
targets=(tests)
for arg in "$@"; do
  if [ -e "${arg%%::*}" ]; then targets=(); break; fi
done
exec python -m pytest -n "${LFD_TEST_WORKERS:-3}" --dist loadfile "${targets[@]}" "$@"
