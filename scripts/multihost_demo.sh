#!/usr/bin/env bash
# A distributed run across hosts, proven on one machine (one network namespace per process):
#   scripts/multihost_demo.sh OUT_DIR [--tls] [--fault partition:NODE@T] [--delay-ms MS]
# Needs root (network namespaces); sets up .venv on first use.  See docs/deployment.md and
# `scripts/multihost_demo.sh --help`.
set -euo pipefail
source "$(dirname "$0")/_venv.sh"
exec python "$REPO/scripts/multihost/demo.py" "$@"
