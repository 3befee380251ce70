#!/usr/bin/env bash
# Soak test: a fresh stack for --minutes (default 10) with a push every 20 s and a new goal
# every 60 s; prints per-minute rates, memory growth and watchdog events; exit 0 when passed.
# Usage: scripts/soak.sh [--minutes M] [--robot fixed|mobile] [--json FILE] (hmppi soak --help)
# Runs in its own ROS domain (never the exported one), so it can run beside scripts/run.sh.
set -eo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
source "$root/scripts/setup.sh"
cd "$root"
export OMP_NUM_THREADS=1
exec hmppi soak "$@"
