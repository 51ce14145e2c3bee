#!/usr/bin/env bash
# The project's main job (sets up .venv on first use): the 600 km/h reference scenario on the
# nominal elastic guideway, distributed (one OS process per node over Zenoh, loopback only),
# recorded to out/run_600kmh/run.mcap, summary printed.  Extra arguments go to `maglev run`
# (e.g. --mode single, --duration-s 1, --zenoh-router tcp/127.0.0.1:7448).
set -euo pipefail
source "$(dirname "$0")/_venv.sh"
cd "$REPO"
OUT="${OUT:-out}"
mkdir -p "$OUT"
maglev guideway info
maglev guideway moving-load --speed-kmh 600 --force-n 36700 --count 48 --spacing-m 1.55 \
    --out "$OUT/moving_load_600kmh.csv" --plot "$OUT/moving_load_600kmh.png"
maglev run --speed-kmh 600 --duration-s 3 --out "$OUT/run_600kmh" --overwrite "$@"
maglev bag info "$OUT/run_600kmh/run.mcap"
