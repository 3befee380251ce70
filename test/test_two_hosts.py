"""The planner on a second "host": two network namespaces joined by a veth pair.

The pure parts (environment, counters, latency pairing, stale-namespace detection) are checked
on hand-made inputs. The ``ros`` tests run ``python -m hmppi_ros.tools.two_hosts`` for real:
the goal must be reached with the planner across the link, traffic must cross the veth both
ways (so not shared memory), and the namespaces and processes must be gone afterwards, also
after a SIGTERM in the middle. They skip, with the tool's reason, where ``ip netns`` is not
allowed (not root, or a sandbox).
"""

import json
import os
from pathlib import Path
import signal
import subprocess
import sys
import time

import pytest

from hmppi_ros.tools import two_hosts as th

ROOT = Path(__file__).resolve().parents[1]


def test_env_subnet_and_static():
    base = {'ROS_STATIC_PEERS': 'elsewhere', 'ROS_LOCALHOST_ONLY': '1', 'KEEP': 'x'}
    env = th.dds_env(43, 'subnet', '10.200.0.2', base=base)
    assert env['ROS_DOMAIN_ID'] == '43'
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'SUBNET'
    assert 'ROS_STATIC_PEERS' not in env and 'ROS_LOCALHOST_ONLY' not in env
    assert env['FASTDDS_BUILTIN_TRANSPORTS'] == 'UDPv4'
    assert env['KEEP'] == 'x'
    env = th.dds_env(43, 'static', '10.200.0.2', base=base)
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    assert env['ROS_STATIC_PEERS'] == '10.200.0.2'
    with pytest.raises(ValueError, match='subnet or static'):
        th.dds_env(43, 'multicast', '10.200.0.2', base={})


def test_link_counters_parse_ip_s_link():
    text = """3: veth_a@if2: <BROADCAST,MULTICAST,UP,LOWER_UP> mtu 1500 qdisc noqueue state UP
    link/ether 5e:2f:1c:aa:bb:cc brd ff:ff:ff:ff:ff:ff link-netns hmppi2h_1_b
    RX:  bytes packets errors dropped  missed   mcast
       7875710   21811      0       0       0       0
    TX:  bytes packets errors dropped carrier collsns
       1030132    1248      0       0       0       0
"""
    assert th.link_counters(text) == {'rx_bytes': 7875710, 'rx_packets': 21811,
                                      'tx_bytes': 1030132, 'tx_packets': 1248}
    assert th.link_counters('Device "veth_a" does not exist.') == {}


def test_stale_namespaces_only_ours_and_dead():
    listing = ('hmppi2h_100_a (id: 0)\nhmppi2h_100_b (id: 1)\nhmppi2h_200_a\n'
               'other_300_a\nhmppi2h_x_a\n')
    assert th.stale_namespaces(listing, alive=lambda pid: pid == 200) == [
        'hmppi2h_100_a', 'hmppi2h_100_b']
    assert th.namespace_names(7) == {'a': 'hmppi2h_7_a', 'b': 'hmppi2h_7_b'}


def test_paired_delays_and_stats():
    a = {10: 1_000_000, 20: 2_000_000, 30: 3_000_000}
    b = {10: 1_500_000, 20: 2_250_000, 40: 9}
    assert th.paired_delays(a, b) == [500_000, 250_000]
    s = th.stats_ms([500_000, 250_000])
    assert s['n'] == 2 and s['max'] == pytest.approx(0.5) and s['p50'] == pytest.approx(0.375)
    assert th.stats_ms([]) == {'n': 0, 'p50': None, 'p90': None, 'p99': None, 'max': None}


def test_reference_ages_map_sim_time_through_a_local_stream():
    # Local ee_pose: sim t (ns) arrives at monotonic 5 s + t + 0.2 ms.
    clock = [(t, 5_000_000_000 + t + 200_000) for t in range(0, 100_000_001, 10_000_000)]
    # A reference stamped at sim 35 ms arrives 12 ms of monotonic time after that instant.
    refs = {35_000_000: 5_000_000_000 + 35_000_000 + 200_000 + 12_000_000,
            500_000_000: 1}   # outside the mapped span: left out
    ages = th.reference_ages(refs, clock)
    assert ages == [pytest.approx(12_000_000)]
    assert th.reference_ages(refs, clock[:1]) == []


def test_summarise_directions():
    pa = {'reference': [[1, 100], [2, 200]], 'ee_pose': [[5, 1_300_000], [6, 1_400_000]]}
    pb = {'reference': [[1, 400_100], [2, 300_200]], 'ee_pose': [[5, 1_000_000], [6, 1_000_000]]}
    s = th.summarise(pa, pb)
    # reference goes A -> B: B minus A; ee_pose goes B -> A: A minus B.
    assert s['reference_added_ms']['max'] == pytest.approx(0.4)
    assert s['ee_pose_added_ms']['max'] == pytest.approx(0.4)
    assert s['ee_pose_added_ms']['n'] == 2
    assert s['received'] == {'a': {'reference': 2, 'ee_pose': 2},
                             'b': {'reference': 2, 'ee_pose': 2}}


def test_bad_set_rule_is_refused_before_anything_starts(capsys):
    with pytest.raises(SystemExit) as exc:
        th.main(['--set', 'planner:rate=5'])
    assert exc.value.code == 2
    assert '--set wants sim|planner|controller:NAME:=VALUE' in capsys.readouterr().err
    assert th.parse_rules(['planner:rate:=5.0', 'sim:gui:=false']) == {
        'sim': ['gui:=false'], 'planner': ['rate:=5.0'], 'controller': []}


# --------------------------------------------------------------------------------------------

def _netns_list():
    try:
        return subprocess.run(['ip', 'netns', 'list'], capture_output=True, text=True,
                              timeout=20).stdout
    except OSError:
        return ''


def _gone(pid):
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    # A zombie child of a finished run counts as gone.
    try:
        state = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()[0]
    except OSError:
        return True
    return state == 'Z'


def _tool(tmp_path, *args):
    out = tmp_path / 'two_hosts.json'
    cmd = [sys.executable, '-m', 'hmppi_ros.tools.two_hosts', '--json', str(out),
           '--log-dir', str(tmp_path / 'logs'), *args]
    env = dict(os.environ, PYTHONUNBUFFERED='1')
    return cmd, env, out


@pytest.mark.ros
def test_planner_on_the_other_host_reaches_the_goal(tmp_path):
    cmd, env, out = _tool(tmp_path, '--timeout', '240', '--measure', '3')
    p = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=420)
    if p.returncode == th.EXIT_SKIP:
        pytest.skip(p.stderr.strip().splitlines()[-1])
    result = json.loads(out.read_text())
    assert p.returncode == 0, f'{p.stdout}\n{p.stderr}'
    assert result['goal_reached'] is True
    assert result['hosts'] == {'sim': 'b', 'controller': 'b', 'planner': 'a'}
    # Reached (above, seen over the link); 3 s later the arm has not fallen or run off. Not
    # held inside the 1 cm of "reached": at rest the reference moves the hand by up to 1.4 cm
    # in lock-step (settled_max_error_m, docs/impedance.md; issue 15), and two fresh-clone
    # runs beside a CPU-heavy job ended the measurement 1.0-2.4 cm off.
    planner = result['diagnostics']['hmppi_planner: planning']
    assert planner['position_error_m'] < 0.10, planner
    # The traffic crossed the veth both ways: joint_states and /clock (1 kHz each) to the
    # planner, references back. Shared memory would leave only discovery on the link.
    veth = result['veth']
    assert veth['a']['rx_packets'] > 2000, veth
    assert veth['b']['rx_packets'] > 50, veth
    # Both counters are read while traffic still flows: equal up to packets in flight.
    sent = veth['b']['tx_packets']
    assert abs(veth['a']['rx_packets'] - sent) <= 0.01 * sent, veth
    lat = result['reference_added_ms']
    assert lat['n'] >= 10 and lat['p50'] is not None
    assert result['reference_age_ms']['n'] >= 10
    # Torn down: no namespace of this run, no process left.
    listing = _netns_list()
    assert all(ns not in listing for ns in result['namespaces'].values()), listing
    assert all(_gone(pid) for pid in result['pids'].values()), result['pids']


@pytest.mark.ros
def test_sigterm_tears_the_hosts_down(tmp_path):
    cmd, env, out = _tool(tmp_path, '--timeout', '120')
    p = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    try:
        line = p.stdout.readline()
        if not line:
            p.wait(30)
            if p.returncode == th.EXIT_SKIP:
                pytest.skip(p.stderr.read().strip().splitlines()[-1])
            pytest.fail(f'no start line; exit {p.returncode}: {p.stderr.read()}')
        assert line.startswith('[two_hosts] split:'), line
        ns = [w for w in line.replace(',', ' ').split() if w.startswith(th.PREFIX)]
        assert len(ns) == 2 and all(n in _netns_list() for n in ns)
        time.sleep(1.0)   # the nodes are starting inside the namespaces
        p.send_signal(signal.SIGTERM)
        p.wait(60)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait(10)
    assert p.returncode == 128 + signal.SIGTERM
    listing = _netns_list()
    assert all(n not in listing for n in ns), listing
    result = json.loads(out.read_text()) if out.exists() else {}
    assert all(_gone(pid) for pid in result.get('pids', {}).values())
