#!/usr/bin/env bash
# Run the test suite (sets up .venv on first use).  Extra arguments go to pytest.
set -euo pipefail
source "$(dirname "$0")/_venv.sh"
cd "$REPO"
exec python -m pytest -n 2 "$@"
