"""Node faults on the real three-node stack: the controller and the planner killed mid-motion
(the arm holds, then the restarted node picks the task up), the simulator killed and restarted
(the others follow /clock back to zero and reach the goal again).

Real processes in an isolated ROS_DOMAIN_ID (conftest's ``start_stack``), localhost
discovery; waits are on messages, log lines and exits, never fixed sleeps, and every figure
asserted is counted in sim time (the wall-clock ones are printed only: a loaded machine
stretches them). The scenarios are hmppi_ros.tools.faults (also run by `hmppi faults`).
"""

import numpy as np
import pytest

from hmppi_ros.core.config import config_path, load_config
from hmppi_ros.tools import faults

pytestmark = pytest.mark.ros
DEFAULT_GOAL, READY_HAND = faults.two_goals(config_path('fixed'))
COMMAND_TIMEOUT_MS = 1e3 * load_config(config_path('fixed'), 'hmppi_sim').command_timeout


@pytest.fixture
def probe(start_stack):
    # The restarted nodes must stop cleanly too: start_stack checks every exit code.
    s, obs = start_stack('fixed')
    p = faults.Probe(s, obs)
    p.up(timeout=240.0)
    return p


# Known defect (issue 15 note): a node restarted in the same domain sometimes gets no /clock or
# joint_states for minutes (seen on the first round's node code too); both full-suite runs of
# this stop failed once here (that, and a 1.6 cm drift fixed below). Non-strict: a pass shows.
@pytest.mark.xfail(strict=False, reason='restarted node can miss discovery (issue 15 note)')
def test_controller_then_planner_killed_mid_motion(probe):
    probe.until_moving()
    f = faults.kill_controller(probe, hold_s=5.0)
    print('controller killed:', f)
    # The sim's watchdog: command_timeout after the last command, to the 1 ms physics step
    # (sim times are float sums of steps: allow half a step of rounding).
    assert COMMAND_TIMEOUT_MS - 0.5 <= f['hold_after_last_command_ms'] <= COMMAND_TIMEOUT_MS + 5
    assert f['drift_max_m'] < 0.1       # it brakes: a few cm of coasting
    assert f['drift_last_2s_m'] < 0.002  # and then stays put
    assert f['sim_diag_level'] == 1 and 'holding the arm' in f['sim_diag_message'], f
    assert f['restart_to_commands_s'] > 0.0 and f['restart_to_tracking_s'] > 0.0

    # Away from the default goal, so that the restarted planner has a way to go back.
    # The controller first finishes the last reference (up to its end), then holds: the 2 s
    # window starts 1.5 s after it logs the hold (0.5 s left 1.2-1.6 cm of the reference's tail
    # in the window once reaching got faster, docs/motion.md).
    g = faults.kill_planner(probe, goal=READY_HAND, settle_s=1.5)
    print('planner killed:', g)
    assert g['drift_m'] < 0.01, g       # < 1 cm over 2 s while the planner is down
    assert g['controller_diag_level'] == 1 and 'holding' in g['controller_diag_message']
    # The restarted planner planned from the current state to its default goal and got there.
    np.testing.assert_allclose(g['goal_after_restart'], DEFAULT_GOAL)
    assert g['position_error_after_restart_m'] < 0.01


def test_sim_restart_others_follow_the_clock_back(probe):
    probe.until_reached()
    f = faults.restart_sim(probe)
    print('sim restarted:', f)
    assert '/clock stopped' in f['controller_message_while_down']
    assert '/clock stopped' in f['planner_message_while_down']
    assert f['sim_time_after_restart_s'] < f['sim_time_at_kill_s']
    assert f['time_to_goal_after_restart_s'] > 0.0  # a real motion from the start pose
    for n in ('planner', 'controller'):
        assert probe.diag(n)['clock_jumps_back'] == 1
