#!/bin/sh
# The ROS 2 demo, entirely inside a private loopback-only network namespace (needs root):
# write a two-camera bag of a test object (seen by the config's cameras through
# config/extrinsics.yaml, or EXTRINSICS), then run `dagdiff node` (reading the same extrinsics),
# `dagdiff replay` and `dagdiff echo` together and print the ranked pairs the node publishes on
# /dual_grasps.
#   scripts/demo_ros.sh [OBJECT [EXTRINSICS]]
#     OBJECT: tray (default), box, bucket, cylinder, plank, or a library object FAMILY:SEED
#     EXTRINSICS: a camera layout in config/, e.g. extrinsics-near.yaml (cameras 1 m away, which
#     plan from full-resolution captures:
#     `DECIMATION=1 scripts/demo_ros.sh stool:11 extrinsics-near.yaml`)
#   DECIMATION: of the 848 x 480 depth images in the bag (default 2: 424 x 240)
set -eu
cd "$(dirname "$0")/.."
OBJECT=${1:-tray}
EXTRINSICS=${2:-}
DECIMATION=${DECIMATION:-2}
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
if [ -n "$EXTRINSICS" ]; then
    set -- --extrinsics "config/$EXTRINSICS"
    NODE_ARGS="--ros-args -p extrinsics:=$EXTRINSICS"
else
    set --
    NODE_ARGS=
fi
"$TARGET/release/examples/ros_capture_bag" --out "$WORK/bag" --object "$OBJECT" --frames 3 --rate 2 \
    --decimation "$DECIMATION" "$@"
export RUST_LOG=${RUST_LOG:-warn,ros2_client::rosout=info,ros2_client::distributions=error,rustdds=off}
# shellcheck disable=SC2086 # NODE_ARGS is words on purpose
"$BIN" node --config config/dagdiff.yaml $NODE_ARGS 2>"$WORK/node.log" &
NODE_PID=$!
"$BIN" echo /dual_grasps --once --timeout 120 >"$WORK/echo.yaml" &
ECHO_PID=$!
"$BIN" replay "$WORK/bag" --delay 3
wait "$ECHO_PID"
echo "== node log:"; cat "$WORK/node.log"
echo "== first /dual_grasps message (as ros2 topic echo prints it):"
cat "$WORK/echo.yaml"
