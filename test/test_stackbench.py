"""``hmppi bench --stack``: the pieces that do not need a running stack."""

import os
import time

import pytest

from hmppi_ros.tools import stackbench


def test_per_window_summary_reports_median_and_the_worst_window():
    assert stackbench.summary([480.0, 490.0, 470.0, None], min) == {
        'median': 480.0, 'worst': 470.0, 'n': 3}
    assert stackbench.summary([1.0, 3.0], max)['worst'] == 3.0
    assert stackbench.summary([None, 'x'], min) == {}


def test_set_rules_go_to_their_node_and_bad_ones_say_what_is_expected():
    assert stackbench.parse_sets(['controller:rate:=500.0', 'sim:clock_rate:=1000.0']) == {
        'controller': ['rate:=500.0'], 'sim': ['clock_rate:=1000.0']}
    with pytest.raises(ValueError, match='NODE:NAME:=VALUE'):
        stackbench.parse_sets(['viewer:rate:=1'])
    with pytest.raises(ValueError, match='NODE:NAME:=VALUE'):
        stackbench.parse_sets(['controller:rate=5'])


def test_process_cpu_counts_this_process_busy_time():
    before = stackbench.proc_cpu_s(os.getpid())
    end = time.process_time() + 0.3
    while time.process_time() < end:
        pass
    used = stackbench.proc_cpu_s(os.getpid()) - before
    assert 0.2 <= used <= 2.0
    assert stackbench.proc_cpu_s(2 ** 22 + 12345) is None


def test_machine_idle_is_part_of_the_total():
    idle, total = stackbench.machine_idle_s()
    assert 0 <= idle <= total


def test_bad_arguments_exit_64_with_the_reason(capsys):
    assert stackbench.main(['--stack', '--rate', '0']) == 64
    assert '--rate must be > 0' in capsys.readouterr().err
    assert stackbench.main(['--stack', '--set', 'nowhere']) == 64
    assert 'NODE:NAME:=VALUE' in capsys.readouterr().err
