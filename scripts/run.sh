#!/usr/bin/env bash
# The project's main job (sets up .venv on first use).
set -euo pipefail
source "$(dirname "$0")/_venv.sh"
cd "$REPO"
OUT="${OUT:-out}"
mkdir -p "$OUT"
maglev guideway info
maglev guideway moving-load --speed-kmh 600 --force-n 37000 --count 48 --spacing-m 1.55 \
    --out "$OUT/moving_load_600kmh.csv" --plot "$OUT/moving_load_600kmh.png"
