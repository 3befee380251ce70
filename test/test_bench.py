"""``hmppi bench`` runs end to end and writes the documented JSON (no timing asserts)."""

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
    # The controller is this package's own code: it must always be measured.
    c = data['controller_step_ms']
    assert math.isfinite(c['median']) and c['p90'] >= c['median'] > 0
    for key in ('planner_step_ms', 'peer_pytorch_mppi_step_ms'):
        name = 'planner' if key.startswith('planner') else 'peer'
        if data[key]['median'] is None:
            assert name in data.get('errors', {}), f'{key} missing without an error'
        else:
            assert data[key]['p90'] >= data[key]['median'] > 0
    assert data['threads'] == 1
    assert data['K'] == {'planner': 1000, 'controller': 500, 'peer': 1000}
    assert data['H'] == {'planner': 20, 'controller': 2, 'peer': 20}
    assert data['repeats']['controller'] == 2 * bench.CONTROLLER_FACTOR
    assert data['torch_version'] and data['cpu']
    assert set(data['speedup']) == {'planner_vs_peer', 'controller_vs_planner'}


def test_bench_runs_as_module():
    res = subprocess.run([sys.executable, '-m', 'hmppi_ros.tools.bench', '--help'],
                         capture_output=True, text=True, timeout=60)
    assert res.returncode == 0 and '--repeats' in res.stdout and '--threads' in res.stdout
