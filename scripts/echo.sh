#!/usr/bin/env bash
# Thin wrapper: hmppi echo TOPIC [--count N] [--hz] [--field F]: a topic as YAML, or its rate.
# Joins the newest scripts/run.sh stack (log/latest/ros_env) unless ROS_DOMAIN_ID is exported.
set -eo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
# --help goes straight to the installed tool: no install check, nothing started.
venv="${HMPPI_VENV:-$root/.venv}"
for a in "$@"; do
  if [ "$a" = -h ] || [ "$a" = --help ]; then
    [ -x "$venv/bin/hmppi" ] && exec "$venv/bin/hmppi" echo "$@"
    break
  fi
done
source "$root/scripts/setup.sh"
if [ -z "${ROS_DOMAIN_ID:-}" ] && [ -f "$root/log/latest/ros_env" ]; then
  source "$root/log/latest/ros_env"
fi
exec hmppi echo "$@"
