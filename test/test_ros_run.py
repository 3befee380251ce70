"""scripts/run.sh end to end, per fixed-base robot (the Panda and the iiwa): every topic flows
with the right types, joint names and sizes, the default goal is reached (exit 0), and the
stack stops cleanly (no process left behind).

Real processes in an isolated ROS_DOMAIN_ID (HMPPI_TEST_DOMAINS, default 95-101, outside
test.sh's 5-94), localhost discovery; waits are on messages and exit codes, never fixed sleeps.
"""

import math
import os
import signal
import subprocess

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, WrenchStamped
import pytest
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import JointTrajectory

from conftest import DOMAIN_RANGE, exclude_ids, merged_diagnostics, ROOT, type_name
from hmppi_ros.core.description import load_robot
from hmppi_ros.ros import msgs
from hmppi_ros.stack.domain import DomainLease
from hmppi_ros.stack.launch import Observer, ros_env, shm_clean

pytestmark = pytest.mark.ros

FIXED_TOPICS = {
    '/clock': Clock,
    '/joint_states': JointState,
    '/ee_pose': PoseStamped,
    '/reference_trajectory': JointTrajectory,
    '/effort_controller/commands': Float64MultiArray,
    '/diagnostics': DiagnosticArray,
}


def check_fixed_messages(seen, robot):
    """Names, sizes and frames of one message per topic, for a fixed-base ``robot``."""
    n = robot.n_joints
    js = seen['/joint_states'][-1]
    assert list(js.name) == list(robot.joints)
    assert len(js.position) == len(js.velocity) == len(js.effort) == n
    pose = seen['/ee_pose'][-1]
    assert pose.header.frame_id == 'world'
    p, q = msgs.pose_arrays(pose)
    assert abs(float((q * q).sum()) - 1.0) < 1e-6
    cmd = seen['/effort_controller/commands'][-1]
    assert len(cmd.data) == n and all(math.isfinite(v) for v in cmd.data)
    ref = seen['/reference_trajectory'][-1]
    assert list(ref.joint_names) == list(robot.joints)
    assert len(ref.points) >= 2
    for pt in ref.points:
        assert len(pt.positions) == len(pt.velocities) == len(pt.accelerations) == n
    tfs = [msgs.to_sec(pt.time_from_start) for pt in ref.points]
    assert tfs[0] == 0.0 and all(b > a for a, b in zip(tfs, tfs[1:]))
    assert msgs.to_sec(ref.header.stamp) > 0.0
    clocks = [msgs.to_sec(m.clock) for m in seen['/clock']]
    assert all(b >= a for a, b in zip(clocks, clocks[1:]))


def check_diagnostics(diag, controller=True):
    sim = diag['hmppi_sim: physics']
    for key in ('real_time_factor', 'step_rate_hz', 'step_compute_ms_p50', 'sched_fifo'):
        assert key in sim, key
    plan = diag['hmppi_planner: planning']
    # Compute figures exist once a node has run a cycle in its 1 s window: a report with rate 0
    # (the first, before any plan, when the stack reached its goal within a second or two of
    # the observer's first sample) has nothing to time.
    for key in ('rate_hz', 'position_error_m', 'orientation_error_rad', 'goal_reached') + (
            ('compute_ms_p50', 'compute_ms_max') if plan.get('rate_hz') else ()):
        assert key in plan, key
    assert isinstance(plan['goal_reached'], bool)
    if controller:
        ctrl = diag['hmppi_controller: control']
        for key in ('rate_hz',) + (('compute_ms_p50', 'latency_ms_p50', 'latency_ms_p99')
                                   if ctrl.get('rate_hz') else ()):
            assert key in ctrl, key


@pytest.mark.parametrize('robot_name', ['fixed', 'iiwa'])
def test_run_sh_reaches_default_goal(tmp_path, robot_name):
    robot = load_robot(robot_name)
    lease = DomainLease(*DOMAIN_RANGE, exclude=exclude_ids())
    env = ros_env(lease.domain_id)
    env['HMPPI_LOG_DIR'] = str(tmp_path / 'log')
    out = open(tmp_path / 'run.out', 'w+')
    proc = subprocess.Popen(['bash', str(ROOT / 'scripts' / 'run.sh'), robot_name, '--timeout',
                             '100'], cwd=ROOT, env=env, stdout=out, stderr=subprocess.STDOUT,
                            start_new_session=True)
    obs = Observer(lease.domain_id)

    def report():
        out.flush()
        text = (tmp_path / 'run.out').read_text()
        logs = ''
        for f in sorted((tmp_path / 'log').glob('run_*/*.log')):
            logs += f'\n--- {f.name} ---\n' + '\n'.join(f.read_text().splitlines()[-20:])
        return text + logs

    try:
        seen = {t: obs.watch(t, cls) for t, cls in FIXED_TOPICS.items()}
        seen['/diagnostics'] = obs.watch('/diagnostics', DiagnosticArray, keep=100)

        def all_flowing():
            diag = merged_diagnostics(seen['/diagnostics'])
            return (all(len(seen[t]) >= 3 for t in FIXED_TOPICS) and len(diag) >= 3)

        assert obs.spin_until(lambda: all_flowing() or proc.poll() is not None, 60), \
            'not every topic flowed within 60 s:\n' + \
            ', '.join(f'{t}: {len(v)}' for t, v in seen.items()) + '\n' + report()
        assert proc.poll() in (None, 0), report()
        for t in ('/clock', '/joint_states', '/ee_pose', '/effort_controller/commands'):
            obs.unwatch(t)  # the 1 kHz topics cost CPU the stack needs
        types = dict(obs.node.get_topic_names_and_types())
        for t, cls in FIXED_TOPICS.items():
            assert types.get(t) == [type_name(cls)], (t, types.get(t))
        assert types.get('/hmppi_sim/apply_wrench') == [type_name(WrenchStamped)]
        assert '/goal_pose' in types and '/odom' not in types and '/cmd_vel' not in types
        services = dict(obs.node.get_service_names_and_types())
        assert services.get('/hmppi_sim/push') == ['std_srvs/srv/Trigger']
        assert services.get('/hmppi_sim/reset') == ['std_srvs/srv/Trigger']
        check_fixed_messages(seen, robot)
        check_diagnostics(merged_diagnostics(seen['/diagnostics']))

        # Spin while waiting, so the observer sees the diagnostics until the end.
        assert obs.spin_until(lambda: proc.poll() is not None, 150), report()
        text = report()
        assert proc.returncode == 0, text
        assert 'goal reached' in text
        reached = [d['hmppi_planner: planning']['goal_reached']
                   for d in map(msgs.diagnostics_dict, seen['/diagnostics'])
                   if 'hmppi_planner: planning' in d]
        assert True in reached, text
        # run.sh stopped its nodes: nothing is left in its process group.
        with pytest.raises(ProcessLookupError):
            os.killpg(proc.pid, 0)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGTERM)
            try:
                proc.wait(15)
            except subprocess.TimeoutExpired:
                pass
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        obs.close()
        shm_clean()
        lease.release()
        out.close()
