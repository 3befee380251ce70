"""A wipe task on the live three-node stack (issue 12): ``hmppi task FILE --wait``.

Real processes in an isolated ROS_DOMAIN_ID (HMPPI_TEST_DOMAINS), localhost discovery, sim
time; waits are on messages and on the tool's exit, never fixed sleeps. The figures come from
the wrist sensor (the live stack has no other force), computed twice: by the controller
(``~/wipe_state``) and here from the recorded ``ft_sensor`` and ``ee_pose``.
"""

import json
import os
import subprocess
import sys

from geometry_msgs.msg import PoseStamped, WrenchStamped
import numpy as np
import pytest
from std_msgs.msg import String
import yaml

from hmppi_ros.core.config import WipeConfig
from hmppi_ros.core.force import external_force, SETTLE, wipe_scores
from hmppi_ros.core.rotations import quat_to_matrix
from hmppi_ros.core.task import parse_task
from hmppi_ros.ros import msgs
from hmppi_ros.ros.viz import QOS_LATCHED

pytestmark = pytest.mark.ros
# Sim seconds per wall second (hmppi_sim real_time_pace). The figures are sim-time physics; a
# pace below 1 only gives the planner and controller more wall time per sim second, which a
# 2-core machine shared by several test runs needs (at a load of 10 and pace 1 the planner's
# references came up to 6 s apart). HMPPI_WIPE_PACE=1 runs it in real time.
PACE = float(os.environ.get('HMPPI_WIPE_PACE', '0.5'))

# A 6 cm stroke on stroke_30cm's table: its top (0.2 m) stays clear of the planner's default
# goal (hand at 0.4 m, tool tip at 0.28 m), where the hand goes before the task arrives.
SHORT = {
    'name': 'short_ros', 'robot': 'fixed',
    'table': {'position': [0.55, 0.0], 'size': [0.6, 1.0], 'height': 0.2},
    'path': [[0.45, -0.03], [0.45, 0.03]], 'force': 10.0, 'speed': 0.05, 'timeout': 25.0,
}


# Known defect (issue 12 note): in one full-suite run of four the task stayed in its hover phase
# for the whole 180 s (the controller waits to be within 5 cm of the hover point before the
# descent, and the hand never got there); alone it passed every time (0.86-1.14 N, 100 %,
# 1.3-1.4 mm). Non-strict, so a pass still shows (XPASS) while the hang is found.
@pytest.mark.xfail(strict=False, reason='wipe task can hang in hover (issue 12 note)')
def test_a_wipe_task_on_the_live_stack_holds_the_force_and_the_path(start_stack, tmp_path):
    s, obs = start_stack('fixed', overrides={'sim': [f'real_time_pace:={PACE:.3f}']})
    states = obs.watch('/hmppi_controller/wipe_state', String, keep=100, qos=QOS_LATCHED)
    fts = obs.watch('/ft_sensor', WrenchStamped, keep=200000)
    poses = obs.watch('/ee_pose', PoseStamped, keep=20000)
    task_file = tmp_path / 'short.yaml'
    task_file.write_text(yaml.safe_dump([SHORT]))
    proc = subprocess.Popen([sys.executable, '-m', 'hmppi_ros.tools.cli', 'task', str(task_file),
                             '--wait', '--subscribers', '3', '--timeout', '60',
                             '--wait-timeout', f'{60 + 60 / PACE:.0f}'],
                            env=s.env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True)
    try:
        assert obs.spin_until(lambda: proc.poll() is not None, 120 + 60 / PACE, s), \
            'hmppi task hung'
    finally:
        if proc.poll() is None:
            proc.kill()
    out = proc.stdout.read()
    final = [json.loads(m.data) for m in states]
    final = [st for st in final if st.get('task') == 'short_ros' and st.get('finished')]
    assert final, f'no finished wipe_state\n{out}\n{s.logs()}'
    r = final[-1]['result']
    ev = final[-1]['events']
    print(f'ROS wipe figures (wrist sensor, controller, pace {PACE}):', json.dumps(r))

    # ft_sensor: the hand frame, every physics step (>= 500 Hz of sim time).
    assert fts and fts[-1].header.frame_id == 'panda_hand'
    stamps = np.array([msgs.to_sec(m.header.stamp) for m in fts])
    assert np.median(np.diff(stamps)) <= 0.002 + 1e-9

    # The same figures from our own recording: wrist force made external, on the normal.
    task = parse_task(SHORT)
    pt = np.array([msgs.to_sec(m.header.stamp) for m in poses])
    pos = np.array([msgs.pose_arrays(m)[0] for m in poses])
    quat = np.array([msgs.pose_arrays(m)[1] for m in poses])
    idx = np.clip(np.searchsorted(pt, stamps), 0, len(pt) - 1)
    rot = quat_to_matrix(quat[idx])
    force = np.array([external_force((m.wrench.force.x, m.wrench.force.y, m.wrench.force.z),
                                     r, WipeConfig().tool_mass)[2] for m, r in zip(fts, rot)])
    tcp = pos[idx] + WipeConfig().tool_length * rot[:, :, 2]
    touch = ev['touch_time']
    span = stamps >= touch
    mine = wipe_scores(task, stamps[span], force[span], tcp[span, :2], ev['stroke_end'], True)
    print('ROS wipe figures (wrist sensor, this test):', json.dumps(mine))

    assert proc.returncode == 0, out
    assert r['completed'] and r['success'], r
    assert final[-1]['phase'] >= SETTLE
    # DESIGN §7 success figures on the live stack; the fixed-base figures are
    # 1.5 N / 98 % / 5 mm in lock step (docs/force.md has both).
    for fig in (r, mine):
        assert fig['force_rms_error_n'] <= 2.0
        assert fig['contact_fraction'] >= 0.95
        assert fig['path_rms_error_m'] <= 0.01
    assert abs(mine['force_mean_n'] - task.force) <= 1.0
