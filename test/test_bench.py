"""``hmppi bench`` runs end to end and writes the documented JSON (no timing asserts).

Our own planner and controller must be measured; only the third-party peer may be skipped,
with its reason in ``errors``.
"""

import json
import math
import subprocess
import sys

from hmppi_ros.tools import bench


def test_bench_json_structure(tmp_path, capsys):
    out = tmp_path / 'bench.json'
    assert bench.main(['--json', str(out), '--repeats', '2', '--warmup', '1']) == 0
    printed = capsys.readouterr().out
    assert 'median ms' in printed and 'controller' in printed
    data = json.loads(out.read_text())
    for key in bench.KEYS:
        assert set(data[key]) == {'median', 'p90'}, key
    # The planner and the controller are this package's own code: both must be measured.
    errors = data.get('errors', {})
    assert 'planner' not in errors and 'controller' not in errors, errors
    for key in ('planner_step_ms', 'controller_step_ms'):
        c = data[key]
        assert c['median'] is not None and math.isfinite(c['median']), key
        assert c['p90'] >= c['median'] > 0, key
    # The peer is a third-party package: it may be missing, but then it says why.
    peer = data['peer_pytorch_mppi_step_ms']
    if peer['median'] is None:
        assert errors.get('peer'), 'peer not measured and no reason given'
    else:
        assert peer['p90'] >= peer['median'] > 0
    assert data['threads'] == 1
    assert data['K'] == {'planner': 1000, 'controller': 500, 'peer': 1000}
    assert data['H'] == {'planner': 20, 'controller': 2, 'peer': 20}
    assert data['repeats']['controller'] == 2 * bench.CONTROLLER_FACTOR
    assert data['torch_version'] and data['cpu']
    # One thread: each call's CPU time is at most its wall time, so the medians are ordered
    # up to the two clocks' reading offsets (a CPU median 10.3 us above a 7.18 ms wall median
    # was seen beside a CPU hog): 1 % slack.
    for name, key in (('planner', 'planner_step_ms'), ('controller', 'controller_step_ms')):
        wall = data[key]['median']
        assert 0 < data['cpu_median_ms'][name] <= wall * 1.01 + 0.01, name
    assert set(data['speedup']) == {'planner_vs_peer', 'controller_vs_planner'}


def test_own_benchmark_failure_fails_the_command(monkeypatch, capsys):
    def broken(repeats, warmup):
        raise RuntimeError('planner exploded')

    monkeypatch.setattr(bench, 'bench_planner', broken)
    monkeypatch.setattr(bench, 'bench_peer', broken)
    assert bench.main(['--repeats', '1', '--warmup', '0']) == 1
    out = capsys.readouterr().out
    assert 'planner: not measured (RuntimeError: planner exploded)' in out


def test_missing_peer_is_reported_not_fatal(monkeypatch, tmp_path):
    def missing(repeats, warmup):
        raise ImportError('No module named pytorch_mppi')

    monkeypatch.setattr(bench, 'bench_peer', missing)
    out = tmp_path / 'b.json'
    assert bench.main(['--repeats', '1', '--warmup', '0', '--json', str(out)]) == 0
    data = json.loads(out.read_text())
    assert data['errors'] == {'peer': 'ImportError: No module named pytorch_mppi'}
    assert data['peer_pytorch_mppi_step_ms'] == {'median': None, 'p90': None}
    assert data['planner_step_ms']['median'] > 0


def test_bench_runs_as_module():
    res = subprocess.run([sys.executable, '-m', 'hmppi_ros.tools.bench', '--help'],
                         capture_output=True, text=True, timeout=60)
    assert res.returncode == 0 and '--repeats' in res.stdout and '--threads' in res.stdout


def test_bench_world_times_the_collision_terms_against_the_plain_levels(tmp_path, capsys):
    out = tmp_path / 'bench.json'
    assert bench.main(['--json', str(out), '--repeats', '2', '--warmup', '1',
                       '--world', 'wall']) == 0
    printed = capsys.readouterr().out
    assert 'collision terms, world' in printed and '+obstacle' in printed
    terms = json.loads(out.read_text())['collision_terms']
    assert terms['world'].endswith('wall.yaml')
    assert set(terms['planner']) == {'plain', '+obstacle', '+obstacle+self_collision'}
    assert set(terms['controller']) == {'plain', '+obstacle'}
    assert 'obstacle' in terms['planner_costs']['+obstacle']
    assert 'obstacle' not in terms['planner_costs']['plain']
    for level in ('planner', 'controller'):
        for label, ratio in terms['slowdown'][level].items():
            assert ratio > 0 and math.isfinite(ratio), (level, label)


def test_bench_world_rejects_an_unknown_world(capsys):
    assert bench.main(['--repeats', '1', '--warmup', '0', '--world', 'no_such_world']) == 2
    assert "unknown world 'no_such_world'" in capsys.readouterr().err
