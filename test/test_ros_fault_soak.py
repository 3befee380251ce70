"""The soak: its parts (reference hand heights, the fall check, goals, the CPU hog) on their
own, and a 30 s soak (the short form of `hmppi soak --minutes 10`): three nodes, a push every
10 s and a new goal every 20 s of sim time; it must pass: no node dies, every push is accepted,
the first goal is reached, the hand never falls more than 5 cm below its reference outside the
pushes, memory is sampled and rates are reported per minute.

The short soak runs real processes in an isolated ROS_DOMAIN_ID (conftest's ``domains``),
localhost discovery. Pushes and goals run on sim time, so a loaded machine stretches the run,
not its outcome.
"""

import io
import math
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from hmppi_ros.core.description import load_robot
from hmppi_ros.tools import faults, soak

ROBOT = load_robot('fixed')


def trajectory(stamp, knots, names=ROBOT.joints):
    """A JointTrajectory of ``[(time_from_start, q)]`` stamped ``stamp`` (s)."""
    msg = JointTrajectory()
    msg.header.stamp.sec, msg.header.stamp.nanosec = int(stamp), int(round(stamp % 1 * 1e9))
    msg.joint_names = list(names)
    for t, q in knots:
        pt = JointTrajectoryPoint()
        pt.positions = [float(v) for v in q]
        pt.time_from_start.sec, pt.time_from_start.nanosec = int(t), int(round(t % 1 * 1e9))
        msg.points.append(pt)
    return msg


def test_references_interpolate_the_newest_one_and_hold_its_end():
    refs = soak.References(ROBOT)
    q0 = np.asarray(ROBOT.ready_q)
    q1 = q0 + 0.2
    refs.add(trajectory(10.0, [(0.0, q0), (1.0, q1)]))
    refs.add(trajectory(12.0, [(0.0, q1)]))
    q, base = refs.at([9.0, 10.0, 10.5, 11.5, 12.5])
    assert base is None
    assert np.all(np.isnan(q[0]))                       # before the first reference
    np.testing.assert_allclose(q[1], q0)
    np.testing.assert_allclose(q[2], 0.5 * (q0 + q1))  # halfway between the knots
    np.testing.assert_allclose(q[3], q1)               # past the last knot: its end, held
    np.testing.assert_allclose(q[4], q1)               # the newer reference
    # Reordered names are mapped; a reference lacking a joint, a NaN or an old stamp is not.
    names = list(reversed(ROBOT.joints))
    refs.add(trajectory(13.0, [(0.0, q0[::-1])], names))
    np.testing.assert_allclose(refs.at([13.0])[0][0], q0)
    refs.add(trajectory(14.0, [(0.0, q0[:-1])], ROBOT.joints[:-1]))
    bad = q0.copy()
    bad[2] = math.nan
    refs.add(trajectory(14.0, [(0.0, bad)]))
    refs.add(trajectory(11.0, [(0.0, q1)]))
    assert refs.starts == [10.0, 12.0, 13.0]


def test_fall_check_counts_drops_outside_push_windows():
    refs = soak.References(ROBOT)
    refs.add(trajectory(0.0, [(0.0, ROBOT.ready_q)]))
    hand, _ = faults.hand_pose(ROBOT, ROBOT.ready_q)
    # 1 s at 100 Hz at the reference, then 3 cm low, 6 cm low, 6 cm low inside a push, 2 cm high.
    poses = []
    for k in range(500):
        t = 1.0 + 0.01 * k
        offset = (0.0, -0.03, -0.06, -0.06, 0.02)[k // 100]
        poses.append((t, hand + np.array([0.0, 0.0, offset])))
    t, drop, in_push = soak.falls(ROBOT, refs, poses, [(4.0, 5.0 - 1e-6)], 1.0, 6.0)
    assert t.size == 500
    np.testing.assert_allclose(drop[:100], 0.0, atol=1e-9)
    np.testing.assert_allclose(drop[100:200], 0.03, atol=1e-9)
    np.testing.assert_allclose(drop[400:], -0.02, atol=1e-9)
    assert in_push.sum() == 100 and in_push[300:400].all()
    f = soak.fall_summary({'t': t.tolist(), 'drop': drop.tolist(), 'in_push': in_push.tolist()})
    assert not f['no_fall'] and f['samples_over'] == 100
    assert f['max_drop_m'] == pytest.approx(0.06) and 3.0 <= f['max_drop_t_s'] < 4.0
    assert f['max_drop_in_push_m'] == pytest.approx(0.06)
    # Without the 6 cm outside the push it passes.
    ok = soak.fall_summary({'t': t[:200].tolist(), 'drop': drop[:200].tolist(),
                            'in_push': in_push[:200].tolist()})
    assert ok['no_fall'] and ok['max_drop_m'] == pytest.approx(0.03)


@pytest.mark.parametrize('name', ['fixed', 'iiwa', 'mobile'])
def test_soak_goals_are_seeded_and_within_reach(name):
    robot = load_robot(name)
    a = soak.soak_goals(robot, n=4, seed=0)
    b = soak.soak_goals(robot, n=4, seed=0)
    assert len(a) == 4
    for (pa, qa), (pb, qb) in zip(a, b):
        np.testing.assert_array_equal(pa, pb)
        assert abs(np.linalg.norm(qa) - 1.0) < 1e-9
        assert pa[2] > 0.0
        if not robot.mobile:
            # Within the reach sphere about the shoulder (the description's own bound).
            shoulder = np.array([0.0, 0.0, robot.shoulder_height])
            assert np.linalg.norm(pa - shoulder) <= robot.reach + 1e-6
    assert len({tuple(np.round(p, 6)) for p, _ in a}) == 4


def _cpu_s(pid):
    with open(f'/proc/{pid}/stat') as f:
        fields = f.read().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def _alive(pid):
    try:
        with open(f'/proc/{pid}/stat') as f:
            return f.read().rsplit(')', 1)[1].split()[0] != 'Z'
    except OSError:
        return False


def test_hog_burns_cpu_and_is_killed():
    hog = soak.Hog().start()
    pid = hog.pid
    try:
        t0 = _cpu_s(pid)
        deadline = time.monotonic() + 60.0
        while _cpu_s(pid) - t0 < 0.3 and time.monotonic() < deadline:
            time.sleep(0.05)
        assert _cpu_s(pid) - t0 >= 0.3  # it runs (a share of a core on a loaded machine)
    finally:
        hog.stop()
    assert not _alive(pid)
    hog.stop()  # idempotent


def test_hog_dies_with_its_parent_even_on_sigkill():
    code = ('import sys, time\n'
            'from hmppi_ros.tools import soak\n'
            'h = soak.Hog().start()\n'
            'print(h.pid, flush=True)\n'
            'time.sleep(600)\n')
    parent = subprocess.Popen([sys.executable, '-c', code], stdout=subprocess.PIPE, text=True)
    pid = int(parent.stdout.readline())
    assert _alive(pid)
    parent.send_signal(signal.SIGKILL)
    parent.wait(30)
    deadline = time.monotonic() + 30.0
    while _alive(pid) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not _alive(pid)


@pytest.mark.ros
def test_short_soak(tmp_path, domains):
    out = io.StringIO()
    s = soak.Soak(sim_seconds=30.0, push_every=10.0, goal_every=20.0, sample_every=2.0,
                  log_dir=tmp_path, out=out, domain_range=domains['domain_range'],
                  wall_limit=600.0)
    result = s.run()
    soak.report(result, out)
    text = out.getvalue()
    print(text)
    assert not result['timed_out'], text
    assert not result['crashed'], text
    assert result['exit_codes'] == {'sim': 0, 'planner': 0, 'controller': 0}, text
    assert result['sim_seconds_run'] >= 30.0, text
    # Pushes at 5, 15 and 25 s, goals at 0 and 20 s of sim time.
    assert [round(p['sim_t_s'] / 5.0) * 5 for p in result['pushes']] == [5, 15, 25], text
    assert all(p['success'] for p in result['pushes']), text
    assert len(result['goals']) == 2, text
    # The first goal has 20 s of sim time with two pushes in it: it is reached.
    assert result['goals'][0]['reached'], text
    f = result['fall']
    # 100 Hz ee_pose over 30 s, nearly all with a reference to compare against.
    assert f['samples'] > 2000 and f['no_fall'] and f['max_drop_m'] < soak.FALL_M, text
    for node, m in result['memory'].items():
        assert m['rss_baseline_mib'] > 50 and m['rss_growth'] is not None, (node, m)
    for label, buckets in result['per_minute'].items():
        assert buckets[0]['n'] >= 10 and buckets[0]['median'] > 0, (label, buckets)
    assert result['passed'], text
    assert text.rstrip().endswith('PASSED')
