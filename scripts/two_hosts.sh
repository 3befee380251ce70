#!/usr/bin/env bash
# The planner on one "host", sim and controller on another: two network namespaces joined by
# a veth pair, DDS over UDP on that link only. Needs root for ip netns (exits 77 without).
# Usage: scripts/two_hosts.sh [--discovery subnet|static] [--layout split|single]
#                             [--timeout S] [--measure S] [--json FILE] [--set NODE:NAME:=VALUE]
# Exits 0 once the planner reports goal_reached across the link, 2 on timeout, 3 when a node
# dies; the namespaces and every process are removed on any exit. Docs: docs/two_hosts.md.
set -eo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
source "$root/scripts/setup.sh"
cd "$root"
exec python -m hmppi_ros.tools.two_hosts "$@"
