#!/usr/bin/env bash
# The test command: set up what is missing, then run every test (extra args go to pytest).
set -euo pipefail
REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$REPO/scripts/setup.sh"
# shellcheck disable=SC1091
source "$REPO/scripts/env.sh"
cd "$REPO"
exec python -m pytest tests "$@"
