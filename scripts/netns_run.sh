#!/bin/sh
# Run a command inside a new network namespace whose only interface is loopback (needs root):
# DDS traffic from it can reach nothing beyond this machine.
#   scripts/netns_run.sh CMD [ARGS...]
set -eu
if [ "$#" -eq 0 ]; then
    echo "usage: $0 CMD [ARGS...]" >&2
    exit 2
fi
export DAGDIFF_PRIVATE_NETNS=1 ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
unset ROS_LOCALHOST_ONLY
exec unshare --net -- sh -c 'ip link set lo up && exec "$0" "$@"' "$@"
