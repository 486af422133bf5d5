#!/usr/bin/env bash
# The demo command: set up what is missing, then run the demo (args go to the demo).
set -euo pipefail
REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$REPO/scripts/setup.sh"
# shellcheck disable=SC1091
source "$REPO/scripts/env.sh"
exec python -m lfd_demo.demo "$@"
