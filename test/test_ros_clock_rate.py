"""/clock at ``clock_rate`` (issue 14, docs/performance.md S1) and the planner's state intake (P1).

The sim publishes ``/clock`` every ``round(physics_rate / clock_rate)`` steps while
``joint_states`` stays at the physics rate; with the shipped 100 Hz clock the planner (its 10 Hz
sim-time timer, its state taken on the tick from readers no executor spins) still plans at
its rate and reaches the default goal. Rates are measured over sim time (the stamps), so a
loaded machine's wall-time jitter does not enter.

Real processes in an isolated ROS_DOMAIN_ID (HMPPI_TEST_DOMAINS, default 95-101), localhost
discovery; waits are on messages, never fixed sleeps.
"""

from diagnostic_msgs.msg import DiagnosticArray
import pytest
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from conftest import latest_status
from hmppi_ros.ros import msgs

pytestmark = pytest.mark.ros


def clock_times(clocks):
    return [msgs.to_sec(m.clock) for m in clocks]


def rate_over_sim_time(times):
    """Messages per sim second between the first and the last, and the smallest gap."""
    span = times[-1] - times[0]
    gaps = [b - a for a, b in zip(times, times[1:])]
    return (len(times) - 1) / span, min(gaps), span


def test_planner_reaches_the_default_goal_with_a_100_hz_clock(stack):
    s, obs = stack
    clocks = obs.watch('/clock', Clock, keep=100000)
    diags = obs.watch('/diagnostics', DiagnosticArray, keep=300)

    def planner():
        return latest_status(diags, 'hmppi_planner: planning')

    def reached():
        d = planner()
        return d is not None and d['goal_reached'] is True
    assert obs.spin_until(reached, 180, s), f'{planner()}\n{s.logs()}'
    obs.unwatch('/clock')
    times = clock_times(clocks)
    assert all(b > a for a, b in zip(times, times[1:]))
    rate, min_gap, span = rate_over_sim_time(times)
    print(f'/clock: {len(times)} messages over {span:.2f} s of sim time: {rate:.1f} Hz, '
          f'smallest gap {1e3 * min_gap:.2f} ms')
    assert span > 2.0, span
    # Every 10th physics step: never closer than 10 ms; best-effort drops only lower the rate.
    assert min_gap == pytest.approx(0.01, abs=1e-6), min_gap
    assert 60.0 <= rate <= 100.5, rate

    d = planner()
    assert d['position_error_m'] < 0.01 and d['time_to_goal_s'] > 0.0, d
    # Taken on the tick, each state still passed the stamp checks: nothing out of order, and
    # none "in the future" although the state leads the 100 Hz clock by up to 9 ms.
    assert d['ignored_out_of_order'] == 0 and d['ignored_future'] == 0, d
    assert d['stale_state_skips'] == 0, d
    assert d['clock_jumps_back'] == 0 and d['clock_stalled_s'] < 1.0, d
    # The 10 Hz sim-time timer on a 100 Hz clock: about 10 plans per sim second.
    rates = [x['rate_hz'] for x in (msgs.diagnostics_dict(a).get('hmppi_planner: planning')
                                    for a in diags) if x and x.get('rate_hz', 0) > 0]
    assert rates and 7.0 <= sorted(rates)[len(rates) // 2] <= 11.5, rates
    # The intake node serves no services (no parameter or type-description services).
    names = dict(obs.node.get_service_names_and_types())
    assert not [n for n in names if n.startswith('/hmppi_planner_intake')], names
    assert '/hmppi_planner/set_parameters' in names


def test_sim_publishes_clock_at_clock_rate(start_stack):
    s, obs = start_stack('fixed', nodes=('sim',), overrides={'sim': ['clock_rate:=250.0']})
    clocks = obs.watch('/clock', Clock, keep=100000)
    states = obs.watch('/joint_states', JointState, keep=100000)

    def enough():
        return len(clocks) > 2 and clock_times(clocks)[-1] - clock_times(clocks)[0] >= 3.0
    assert obs.spin_until(enough, 60, s), f'{len(clocks)} /clock\n{s.logs()}'
    obs.unwatch('/clock')
    obs.unwatch('/joint_states')
    rate, min_gap, span = rate_over_sim_time(clock_times(clocks))
    print(f'/clock at clock_rate 250: {rate:.1f} Hz over {span:.2f} s of sim time')
    assert min_gap == pytest.approx(0.004, abs=1e-6), min_gap   # every 4th 1 kHz step
    assert 150.0 <= rate <= 250.5, rate
    js_rate, js_gap, _ = rate_over_sim_time([msgs.to_sec(m.header.stamp) for m in states])
    assert js_gap == pytest.approx(0.001, abs=1e-6)           # joint_states: every step
    assert js_rate > 500.0, js_rate
    assert 'every 4 (250 Hz)' in s.log_tail('sim', 200)
