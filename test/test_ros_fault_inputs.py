"""Bad input never crashes a node and gets the documented answer: bad start-up parameters
(exit 2, one line naming the key), bad goals, commands, references, joint states, pushes and
parameter sets on the running stack, and over-limit torques on a lone simulator.

Real processes in an isolated ROS_DOMAIN_ID (conftest's ``domains`` / ``start_stack``),
localhost discovery; waits are on messages, log lines and exits, never fixed sleeps. The cases
are hmppi_ros.tools.faults (also run by `hmppi faults`, which prints the same table).
"""

import pytest
from std_srvs.srv import Trigger

from hmppi_ros.core.config import config_path
from hmppi_ros.stack.domain import DomainLease
from hmppi_ros.stack.launch import ros_env
from hmppi_ros.tools import faults

pytestmark = pytest.mark.ros


def check(rows):
    text = '\n'.join(f'[{"ok" if r["ok"] else "FAIL"}] {r["input"]} -> {r["produced"]}'
                     for r in rows)
    print(text)
    assert all(r['ok'] for r in rows), text


def test_bad_startup_parameters_exit_cleanly(domains):
    lease = DomainLease(*domains['domain_range'], exclude=domains['exclude'])
    try:
        # The short list: one per node and the missing file (the other kinds of bad value
        # are covered in-process by test_reliability_params.py; `hmppi faults` runs all).
        rows = faults.bad_startups(ros_env(lease.domain_id), config_path('fixed'), full=False)
    finally:
        lease.release()
    check(rows)
    assert len(rows) == len(faults.startup_cases(full=False))


def test_bad_input_to_the_running_stack(start_stack):
    s, obs = start_stack('fixed')
    probe = faults.Probe(s, obs)
    probe.up(timeout=240.0)
    rows = faults.bad_inputs(probe)
    check(rows)
    assert not s.dead()


def test_lone_sim_clips_and_counts_over_limit_torques(start_stack):
    s, obs = start_stack('fixed', nodes=('sim',))
    probe = faults.Probe(s, obs)
    probe.until(lambda: probe.poses and probe.diag('sim') is not None, 120.0, 'the sim')
    check([faults.clip_commands(probe)])
    # Back to the start pose for whoever looks next.
    cli = probe.node.create_client(Trigger, '/hmppi_sim/reset')
    assert cli.wait_for_service(timeout_sec=30.0)
    fut = cli.call_async(Trigger.Request())
    probe.until(fut.done, 30.0, '~/reset')
    assert fut.result().success
