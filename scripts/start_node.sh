#!/usr/bin/env bash
# Start one node of a maglev co-simulation run by hand (e.g. in its own terminal).
#
#   scripts/start_node.sh <node> [node options...]
#
#   <node>: sim_clock | guideway_node | vehicle_node | controller_node | node_container
#           (node_container --node NAME ...: several nodes in one process, docs/runtime.md)
#   e.g.    scripts/start_node.sh controller_node --group 2 --scenario out/run1/scenario.yaml
#
# Which executable runs, first match wins:
#   1. `ros2 run <pkg> <node>` when `ros2` is on PATH and knows the package (a sourced
#      ROS 2 install with this workspace built and sourced); set MAGLEV_NO_ROS2=1 to skip;
#   2. the colcon install: $MAGLEV_INSTALL/<pkg>/lib/<pkg>/<node>, else ros2_ws/install/...;
#   3. the console script of the project's venv (.venv/bin/<node>), else <node> on PATH.
# The node connects to the Zenoh router (--zenoh-router, default tcp/127.0.0.1:7447),
# retrying while it is not up yet, and waits for the sim clock's first step grant: start
# the nodes and the clock in any order.  Exit codes: see docs/runtime.md.
set -euo pipefail
REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
if [ $# -lt 1 ] || [ "$1" = "-h" ] || [ "$1" = "--help" ]; then
    sed -n '2,18p' "${BASH_SOURCE[0]}" | sed 's/^# \{0,1\}//'
    exit 0
fi
NODE="$1"; shift
# every node executable lives in the package maglev_nodes (ros2 run maglev_nodes <node>)
PKG=maglev_nodes
case "$NODE" in
    sim_clock|guideway_node|vehicle_node|controller_node|node_container) ;;
    *) echo "start_node.sh: unknown node '$NODE' (sim_clock, guideway_node, vehicle_node, controller_node, node_container)" >&2
       exit 2 ;;
esac
if [ -z "${MAGLEV_NO_ROS2:-}" ] && command -v ros2 >/dev/null 2>&1 && ros2 pkg prefix "$PKG" >/dev/null 2>&1; then
    echo "start_node.sh: ros2 run $PKG $NODE" >&2
    exec ros2 run "$PKG" "$NODE" "$@"
fi
for base in "${MAGLEV_INSTALL:-}" "$REPO/ros2_ws/install"; do
    if [ -n "$base" ] && [ -x "$base/$PKG/lib/$PKG/$NODE" ]; then
        echo "start_node.sh: $base/$PKG/lib/$PKG/$NODE" >&2
        exec "$base/$PKG/lib/$PKG/$NODE" "$@"
    fi
done
if [ -x "$REPO/.venv/bin/$NODE" ]; then
    echo "start_node.sh: $REPO/.venv/bin/$NODE" >&2
    exec "$REPO/.venv/bin/$NODE" "$@"
fi
if command -v "$NODE" >/dev/null 2>&1; then
    echo "start_node.sh: $(command -v "$NODE")" >&2
    exec "$NODE" "$@"
fi
echo "start_node.sh: no executable for $NODE found (run scripts/run.sh once to set up .venv, or colcon build in ros2_ws)" >&2
exit 2
