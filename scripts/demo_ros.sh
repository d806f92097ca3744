#!/bin/sh
# The ROS 2 demo, entirely inside a private loopback-only network namespace (needs root):
# write a two-camera bag of a test object (seen by the config's cameras through
# config/extrinsics.yaml), then run `dagdiff node`, `dagdiff replay` and `dagdiff echo` together
# and print the ranked pairs the node publishes on /dual_grasps.
#   scripts/demo_ros.sh [OBJECT]      (OBJECT: tray (default), box, bucket, cylinder, plank)
set -eu
cd "$(dirname "$0")/.."
OBJECT=${1:-tray}
TARGET=${CARGO_TARGET_DIR:-target}
CARGO=${CARGO:-cargo}

if [ "${DAGDIFF_PRIVATE_NETNS:-}" != 1 ]; then
    $CARGO build --release --bin dagdiff --example ros_capture_bag
    exec scripts/netns_run.sh "$0" "$@"
fi

BIN=$TARGET/release/dagdiff
WORK=$(mktemp -d)
NODE_PID=
cleanup() {
    if [ -n "$NODE_PID" ]; then kill "$NODE_PID" 2>/dev/null || true; wait "$NODE_PID" 2>/dev/null || true; fi
    rm -rf "$WORK"
}
trap cleanup EXIT INT TERM

echo "== interfaces in this namespace:"; ip -o link show | cut -d: -f2
"$TARGET/release/examples/ros_capture_bag" --out "$WORK/bag" --object "$OBJECT" --frames 3 --rate 2
export RUST_LOG=${RUST_LOG:-warn,ros2_client::rosout=info,ros2_client::distributions=error,rustdds=off}
"$BIN" node --config config/dagdiff.yaml 2>"$WORK/node.log" &
NODE_PID=$!
"$BIN" echo /dual_grasps --once --timeout 120 >"$WORK/echo.yaml" &
ECHO_PID=$!
"$BIN" replay "$WORK/bag" --delay 3
wait "$ECHO_PID"
echo "== node log:"; cat "$WORK/node.log"
echo "== first /dual_grasps message (as ros2 topic echo prints it):"
cat "$WORK/echo.yaml"
