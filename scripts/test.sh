#!/usr/bin/env bash
# The test suite: sets up the venv if needed, isolates DDS, then runs pytest.
# Usage: scripts/test.sh [pytest args]   e.g. scripts/test.sh -m "not ros" -x
set -eo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
source "$root/scripts/setup.sh"
cd "$root"
# Shared memory left by killed DDS participants; only dead ones are removed.
fastdds shm clean >/dev/null 2>&1 || true
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-$(( (RANDOM % 90) + 5 ))}"
export OMP_NUM_THREADS=1
export PYTHONHASHSEED=0
export MPLBACKEND=Agg
python -m pytest "$@"
