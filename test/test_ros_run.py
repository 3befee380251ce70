"""scripts/run.sh end to end: every fixed-base topic flows with the right types and sizes, the
default goal is reached (exit 0), and the stack stops cleanly (no process left behind).

Real processes in an isolated ROS_DOMAIN_ID (95-101, outside test.sh's default 5-94), localhost
discovery; waits are on messages and exit codes, never fixed sleeps.
"""

import math
import os
from pathlib import Path
import signal
import subprocess

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, WrenchStamped
import pytest
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import JointTrajectory

from hmppi_ros.ros import msgs
from hmppi_ros.stack.domain import DomainLease
from hmppi_ros.stack.launch import Observer, ros_env, shm_clean

pytestmark = pytest.mark.ros
ROOT = Path(__file__).resolve().parents[1]

FIXED_TOPICS = {
    '/clock': Clock,
    '/joint_states': JointState,
    '/ee_pose': PoseStamped,
    '/reference_trajectory': JointTrajectory,
    '/effort_controller/commands': Float64MultiArray,
    '/diagnostics': DiagnosticArray,
}


def type_name(cls):
    """Return ``pkg/msg/Name`` of a message class."""
    return f'{cls.__module__.split(".")[0]}/msg/{cls.__name__}'


def exclude_ids():
    env = os.environ.get('ROS_DOMAIN_ID')
    return [int(env)] if env and env.isdigit() else []


def check_fixed_messages(seen):
    """Sizes and frames of one message per topic (shared with the other stack tests)."""
    js = seen['/joint_states'][-1]
    assert list(js.name) == msgs.ARM_JOINTS
    assert len(js.position) == len(js.velocity) == len(js.effort) == 7
    pose = seen['/ee_pose'][-1]
    assert pose.header.frame_id == 'world'
    p, q = msgs.pose_arrays(pose)
    assert abs(float((q * q).sum()) - 1.0) < 1e-6
    cmd = seen['/effort_controller/commands'][-1]
    assert len(cmd.data) == 7 and all(math.isfinite(v) for v in cmd.data)
    ref = seen['/reference_trajectory'][-1]
    assert list(ref.joint_names) == msgs.ARM_JOINTS
    assert len(ref.points) >= 2
    for pt in ref.points:
        assert len(pt.positions) == len(pt.velocities) == len(pt.accelerations) == 7
    tfs = [msgs.to_sec(pt.time_from_start) for pt in ref.points]
    assert tfs[0] == 0.0 and all(b > a for a, b in zip(tfs, tfs[1:]))
    assert msgs.to_sec(ref.header.stamp) > 0.0
    clocks = [msgs.to_sec(m.clock) for m in seen['/clock']]
    assert all(b >= a for a, b in zip(clocks, clocks[1:]))


def merged_diagnostics(arrays):
    out = {}
    for a in arrays:
        out.update(msgs.diagnostics_dict(a))
    return out


def check_diagnostics(diag, controller=True):
    sim = diag['hmppi_sim: physics']
    for key in ('real_time_factor', 'step_rate_hz', 'step_compute_ms_p50', 'sched_fifo'):
        assert key in sim, key
    plan = diag['hmppi_planner: planning']
    for key in ('rate_hz', 'compute_ms_p50', 'compute_ms_max', 'position_error_m',
                'orientation_error_rad', 'goal_reached'):
        assert key in plan, key
    assert isinstance(plan['goal_reached'], bool)
    if controller:
        ctrl = diag['hmppi_controller: control']
        for key in ('rate_hz', 'compute_ms_p50', 'latency_ms_p50', 'latency_ms_p99'):
            assert key in ctrl, key


def test_run_sh_fixed_reaches_default_goal(tmp_path):
    lease = DomainLease(95, 101, exclude=exclude_ids())
    env = ros_env(lease.domain_id)
    env['HMPPI_LOG_DIR'] = str(tmp_path / 'log')
    out = open(tmp_path / 'run.out', 'w+')
    proc = subprocess.Popen(['bash', str(ROOT / 'scripts' / 'run.sh'), 'fixed', '--timeout',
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
        check_fixed_messages(seen)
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
