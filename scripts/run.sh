#!/usr/bin/env bash
# Run the whole stack: hmppi_sim (1 kHz), hmppi_planner (10 Hz), hmppi_controller (200 Hz).
#
# Usage: scripts/run.sh [fixed|mobile|iiwa|ROBOT] [--single-level [--at-1khz]] [--gui]
#                       [--goal X Y Z]
#                       [--keep] [--timeout S] [--only sim,planner,controller] [--params FILE]
#                       [--set NODE:NAME:=VALUE]... [--view] [--view-port N]
#                       [--task FILE] [--world FILE]
#
# --single-level: STORM alone sends torques at its own rate (mode single_level, the report's
# baseline), no controller; with --at-1khz (mode single_level_1khz) it publishes its
# trajectory and the sim tracks it with eq. 1 every physics step (track_reference). The sim's
# command timeout follows the command rate by itself (1.5 intervals; see hmppi_sim).
# The robot names its node config: fixed -> config/fixed_base.yaml, mobile ->
# config/mobile_base.yaml, any other ROBOT -> config/ROBOT.yaml (iiwa: the KUKA LBR iiwa 7).
#
# Exits 0 once the planner reports goal_reached, 2 on timeout, 3 when a node dies (its log tail
# is printed); with --keep it runs until Ctrl-C. Ctrl-C or SIGTERM stops all nodes cleanly.
# Logs: log/run_<time>/{sim,planner,controller}.log (log/latest points at the newest run;
# HMPPI_LOG_DIR replaces log/).
# Join from another shell: the scripts/*.sh wrappers pick up log/latest/ros_env by themselves.
# --task FILE runs a wipe task (DESIGN §7 task file or a built-in name, tasks/) on the stack
# with `hmppi task FILE --wait`: exits 0 when the task completes within tolerance, 1 when it
# ends out of tolerance, 2 on timeout (--timeout S: wall seconds, default the task's + 60).
# --world FILE puts a world file's obstacles (DESIGN §7: boxes and spheres) into the sim and
# hands the same file to the planner and the controller (world_file on all three nodes): a
# shipped world by name (wall, shelf, table, mobile_wall, mobile_table: worlds/) or a path.
# Planner and controller plan around it only where `obstacle` is in their `costs` list (the
# params file, or --set NODE:costs:=[...,obstacle]); the sim counts collisions either way and
# reports collisions and min_clearance_m in /diagnostics.
# --view also starts `hmppi view` (a 3-D view in the browser, http://127.0.0.1:8080 or
# --view-port N; its URL is printed) and keeps the stack running until Ctrl-C, as --keep.
set -eo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"

usage() { awk 'NR > 1 && !/^#/ { exit } NR > 1 { sub(/^# ?/, ""); print }' "${BASH_SOURCE[0]}"; }

robot=fixed
single=0
at1k=0
gui=0
keep=0
goal=()
timeout=""
only="sim,planner,controller"
params=""
sets=()
view=0
view_port=8080
task=""
world=""
while [ $# -gt 0 ]; do
  case "$1" in
    fixed|mobile|iiwa) robot="$1" ;;
    --single-level) single=1 ;;
    --at-1khz) at1k=1 ;;
    --gui) gui=1 ;;
    --keep) keep=1 ;;
    --goal)
      [ $# -ge 4 ] || { echo "[run] --goal needs X Y Z" >&2; exit 64; }
      goal=("$2" "$3" "$4"); shift 3 ;;
    --timeout) [ $# -ge 2 ] || { echo "[run] --timeout needs S" >&2; exit 64; }
      timeout="$2"; shift ;;
    --only) [ $# -ge 2 ] || { echo "[run] --only needs a list" >&2; exit 64; }
      only="$2"; shift ;;
    --params) [ $# -ge 2 ] || { echo "[run] --params needs FILE" >&2; exit 64; }
      params="$2"; shift ;;
    --set) [ $# -ge 2 ] || { echo "[run] --set needs NODE:NAME:=VALUE" >&2; exit 64; }
      sets+=("$2"); shift ;;
    --view) view=1; keep=1 ;;
    --task) [ $# -ge 2 ] || { echo "[run] --task needs FILE" >&2; exit 64; }
      task="$2"; shift ;;
    --world) [ $# -ge 2 ] || { echo "[run] --world needs FILE (or a name in worlds/)" >&2
        exit 64; }
      world="$2"; shift ;;
    --view-port) [ $# -ge 2 ] || { echo "[run] --view-port needs N" >&2; exit 64; }
      [[ "$2" =~ ^[0-9]+$ ]] || { echo "[run] --view-port: not a port: $2" >&2; exit 64; }
      view_port="$2"; view=1; keep=1; shift ;;
    -h|--help) usage; exit 0 ;;
    -*) echo "[run] unknown argument: $1" >&2; usage >&2; exit 64 ;;
    *)
      # Another robot: any name with a node config in config/ (see "Add a robot", README).
      [ -f "$root/config/$1.yaml" ] || { echo "[run] unknown robot or argument: $1 (no" \
        "config/$1.yaml)" >&2; usage >&2; exit 64; }
      robot="$1" ;;
  esac
  shift
done
if [ -n "$world" ]; then
  # A path is made absolute (the nodes run in the repository root); a name must be shipped.
  if [ -f "$world" ]; then
    world="$(cd "$(dirname "$world")" && pwd)/$(basename "$world")"
  elif [[ "$world" != */* && "$world" != *.yaml && "$world" != *.yml ]] &&
       [ -f "$root/worlds/$world.yaml" ]; then
    :
  else
    shipped="$(cd "$root/worlds" && ls -- *.yaml 2>/dev/null | sed 's/[.]yaml$//' | paste -sd ' ')"
    echo "[run] --world: no such world file or shipped world: $world (shipped: $shipped)" >&2
    exit 64
  fi
  # The nodes read and check the file itself (a malformed one: exit 2 with the reason).
fi
source "$root/scripts/setup.sh"
set +e  # from here on we look at exit codes ourselves
cd "$root"
if [ -z "$params" ]; then
  params="$root/config/${robot}.yaml"
  [ -f "$root/config/${robot}_base.yaml" ] && params="$root/config/${robot}_base.yaml"
fi
[ -f "$params" ] || { echo "[run] no such params file: $params" >&2; exit 64; }
user_timeout="$timeout"
if [ -z "$timeout" ]; then
  # A mobile base drives first: give it longer (the robot description says whether it has one).
  mobile="$(python -c 'import sys
from hmppi_ros.core.config import load_config, robot_of
print(int(robot_of(load_config(sys.argv[1], "hmppi_sim")).mobile))' "$params" 2>/dev/null)"
  [ "$mobile" = 1 ] && timeout=240 || timeout=120
fi

# A double parameter must be written as a double on the ROS command line ("1" is an integer).
float() { awk -v v="$1" 'BEGIN { printf "%.6f", v }'; }
for v in "${goal[@]}"; do
  awk -v v="$v" 'BEGIN { exit !(v ~ /^[-+]?([0-9]+[.]?[0-9]*|[.][0-9]+)([eE][-+]?[0-9]+)?$/) }' \
    || { echo "[run] --goal: not a number: $v" >&2; exit 64; }
done
# kill -0 also succeeds on a zombie (exited, not yet reaped): look at the process state.
alive() {
  local s
  s="$(cat "/proc/$1/stat" 2>/dev/null)" || return 1
  s="${s##*) }"
  [ "${s%% *}" != Z ]
}

export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
if [ -z "${ROS_DOMAIN_ID:-}" ]; then
  ROS_DOMAIN_ID="$(hmppi domain)" || { echo "[run] no free ROS_DOMAIN_ID" >&2; exit 1; }
fi
export ROS_DOMAIN_ID
export OMP_NUM_THREADS=1

logbase="${HMPPI_LOG_DIR:-$root/log}"
logdir="$logbase/run_$(date +%Y%m%d_%H%M%S)_$$"
mkdir -p "$logdir"
ln -sfn "$logdir" "$logbase/latest"
printf 'export ROS_DOMAIN_ID=%s\nexport ROS_AUTOMATIC_DISCOVERY_RANGE=%s\n' \
  "$ROS_DOMAIN_ID" "$ROS_AUTOMATIC_DISCOVERY_RANGE" > "$logdir/ros_env"

# Per-node overrides.
sim_args=()
planner_args=()
controller_args=()
[ "$gui" = 1 ] && sim_args+=(-p gui:=true)
[ "$at1k" = 1 ] && [ "$single" = 0 ] && { echo "[run] --at-1khz needs --single-level" >&2; exit 64; }
if [ "$single" = 1 ]; then
  if [ "$at1k" = 1 ]; then
    planner_args+=(-p mode:=single_level_1khz)
    sim_args+=(-p track_reference:=true)
  else
    planner_args+=(-p mode:=single_level)
    # The planner's torques come every 1/rate s: the sim must hold them that long, not 50 ms
    # (the sim also stretches its timeout to 1.5 measured intervals; this covers the first).
    sim_args+=(-p command_timeout:=0.25)
  fi
  only="${only//,controller/}"; only="${only//controller,/}"
  [ "$only" = controller ] && only=""
fi
if [ -n "$world" ]; then
  # Quoted for the ROS parameter parser: a world_file is always a string.
  sim_args+=(-p "world_file:='$world'")
  planner_args+=(-p "world_file:='$world'")
  controller_args+=(-p "world_file:='$world'")
fi
if [ ${#goal[@]} -eq 3 ]; then
  planner_args+=(-p "goal_position:=[$(float "${goal[0]}"), $(float "${goal[1]}"), $(float "${goal[2]}")]")
fi
for s in "${sets[@]}"; do
  node="${s%%:*}"; rule="${s#*:}"
  case "$node" in
    sim) sim_args+=(-p "$rule") ;;
    planner) planner_args+=(-p "$rule") ;;
    controller) controller_args+=(-p "$rule") ;;
    *) echo "[run] --set wants sim|planner|controller:NAME:=VALUE, got $s" >&2; exit 64 ;;
  esac
done

pids=()
names=()
stopping=0

cleanup() {
  [ "$stopping" = 1 ] && return
  stopping=1
  trap '' INT TERM
  [ -n "${status_pid:-}" ] && kill -TERM "$status_pid" 2>/dev/null
  # SIGTERM, not SIGINT: the nodes treat a second SIGINT (after the terminal's Ctrl-C) as
  # "interrupt now", while SIGTERM always means "shut down cleanly".
  for pid in "${pids[@]}"; do kill -TERM "$pid" 2>/dev/null; done
  local deadline=$((SECONDS + 8))
  for pid in "${pids[@]}"; do
    while alive "$pid" && [ $SECONDS -lt $deadline ]; do sleep 0.1; done
    if alive "$pid"; then
      echo "[run] pid $pid did not stop; killing it" >&2
      kill -KILL "$pid" 2>/dev/null
    fi
  done
  wait 2>/dev/null
  # Shared memory of participants that died without cleaning up (live ones are kept).
  fastdds shm clean >/dev/null 2>&1 || true
}
trap 'echo; echo "[run] interrupted: stopping the nodes" >&2; cleanup; exit 130' INT
trap 'echo "[run] terminated: stopping the nodes" >&2; cleanup; exit 143' TERM
trap cleanup EXIT

start() {
  local name="$1"; shift
  "$@" > "$logdir/$name.log" 2>&1 &
  pids+=($!)
  names+=("$name")
}

has() { [[ ",$only," == *",$1,"* ]]; }
has sim && start sim hmppi_sim --ros-args --params-file "$params" "${sim_args[@]}"
has planner && start planner hmppi_planner --ros-args --params-file "$params" "${planner_args[@]}"
has controller && start controller hmppi_controller --ros-args --params-file "$params" \
  "${controller_args[@]}"
[ ${#pids[@]} -gt 0 ] || { echo "[run] nothing to start (--only $only)" >&2; exit 64; }

mode=hierarchical; [ "$single" = 1 ] && mode=single_level
[ "$at1k" = 1 ] && mode=single_level_1khz
echo "[run] $robot robot, $mode, nodes: ${names[*]} (pids ${pids[*]})"
echo "[run] ROS_DOMAIN_ID=$ROS_DOMAIN_ID ROS_AUTOMATIC_DISCOVERY_RANGE=$ROS_AUTOMATIC_DISCOVERY_RANGE"
[ -n "$world" ] && echo "[run] world: ${world#"$root"/} (world_file of every node)"
echo "[run] logs in ${logdir#"$root"/}; watch with: scripts/echo.sh ee_pose"

status_args=()
for pid in "${pids[@]}"; do status_args+=(--pid "$pid"); done
if [ "$view" = 1 ]; then
  # Beside the nodes (stopped with them), not watched by the status monitor: a closed view
  # does not end the run.
  view_args=(--view-port "$view_port")
  # The world's obstacles (or the task's table) drawn in the page too.
  if [ -n "$world" ]; then view_args+=(--world "$world")
  elif [ -n "$task" ]; then view_args+=(--world "$task"); fi
  start view hmppi view "${view_args[@]}"
  for _ in $(seq 120); do
    grep -q 'open http' "$logdir/view.log" 2>/dev/null && break
    alive "${pids[-1]}" || break
    sleep 0.5
  done
  url="$(grep -o 'open http[^ ]*' "$logdir/view.log" 2>/dev/null | head -n 1)"
  if [ -n "$url" ]; then
    echo "[run] view: ${url#open } (Ctrl-C stops the stack and the view)"
  else
    echo "[run] view did not start; see ${logdir#"$root"/}/view.log" >&2
  fi
fi
if [ -n "$task" ]; then
  task_args=(--wait --subscribers 3 --timeout 120)
  [ -n "$user_timeout" ] && task_args+=(--wait-timeout "$user_timeout")
  hmppi task "$task" "${task_args[@]}" "${status_args[@]}" &
elif [ "$keep" = 1 ]; then
  hmppi status "${status_args[@]}" &
else
  hmppi status --wait-goal --timeout "$timeout" "${status_args[@]}" &
fi
status_pid=$!
# `wait` (not a foreground command) so a trapped signal runs the cleanup at once.
wait "$status_pid"
rc=$?
status_pid=""

case $rc in
  0) [ -n "$task" ] && echo "[run] done: task completed within tolerance" ||
     { [ "$keep" = 1 ] || echo "[run] done: goal reached"; } ;;
  1) [ -n "$task" ] &&
     echo "[run] failed: task out of tolerance (logs in ${logdir#"$root"/})" >&2 ;;
  2) echo "[run] failed: $([ -n "$task" ] && echo "task not finished" || echo "goal not" \
       "reached") within the timeout (logs in ${logdir#"$root"/})" >&2 ;;
  3)
    for i in "${!pids[@]}"; do
      if ! alive "${pids[$i]}"; then
        wait "${pids[$i]}"; code=$?
        echo "[run] failed: ${names[$i]} exited with code $code; last lines of its log:" >&2
        tail -n 15 "$logdir/${names[$i]}.log" | sed 's/^/    /' >&2
      fi
    done ;;
  *) echo "[run] status monitor ended with code $rc" >&2 ;;
esac
exit $rc
