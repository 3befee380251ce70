#!/usr/bin/env bash
# Soak test: a fresh stack for --minutes (default 10) with a push every 20 s and a new goal
# every 60 s of sim time; prints per-minute rates and sim RTF, memory growth, the fall check
# (hand vs its reference's hand) and watchdog events; exit 0 when passed. --hog runs a CPU hog
# (nice -n 0 python -c 'while True: pass') beside it, started and always killed by the tool.
# Usage: scripts/soak.sh [--minutes M] [--robot fixed|mobile|iiwa] [--hog] [--json FILE]
#        (hmppi soak --help)
# Runs in its own ROS domain (never the exported one), so it can run beside scripts/run.sh.
set -eo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
# --help goes straight to the installed tool: no install check, nothing started.
venv="${HMPPI_VENV:-$root/.venv}"
for a in "$@"; do
  if [ "$a" = -h ] || [ "$a" = --help ]; then
    [ -x "$venv/bin/hmppi" ] && exec "$venv/bin/hmppi" soak "$@"
    break
  fi
done
source "$root/scripts/setup.sh"
cd "$root"
export OMP_NUM_THREADS=1
exec hmppi soak "$@"
