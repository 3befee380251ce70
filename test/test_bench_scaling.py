"""``hmppi bench --scaling``: the grid, the fit and the K search.

The fit and the search are checked on synthetic timings (exact answers); the real run on a tiny
grid is checked for its structure and for growth only between its extreme planner cells, 160x
apart in K*H (about 10x in time), which no load burst can reverse. No timing thresholds.
"""

import json

import pytest

from hmppi_ros.tools import bench


def test_fit_recovers_an_exact_line():
    rows = [{'K': k, 'H': h, 'median_ms': 0.5 + 2e-4 * k * h}
            for k in (100, 400, 1600) for h in (5, 10)]
    fit = bench.fit_linear(rows)
    assert fit['a_ms'] == pytest.approx(0.5, rel=1e-9)
    assert fit['b_us_per_sample_step'] == pytest.approx(0.2, rel=1e-9)
    assert fit['r2'] == pytest.approx(1.0)
    assert fit['max_rel_error'] < 1e-9


def test_fit_weighs_small_cells_like_large_ones():
    # Exact line except the largest cell, 2x slow (say it left the cache): the intercept must
    # still come from the small cells, not be dragged negative by the outlier.
    rows = [{'K': k, 'H': 10, 'median_ms': 1.0 + 1e-3 * k * 10} for k in (100, 200, 400, 800)]
    rows.append({'K': 10000, 'H': 10, 'median_ms': 2 * (1.0 + 1e-3 * 10000 * 10)})
    fit = bench.fit_linear(rows)
    assert fit['a_ms'] > 0.5
    assert fit['max_rel_error'] > 0.3   # the outlier shows


def test_fit_needs_two_sizes():
    fit = bench.fit_linear([{'K': 100, 'H': 10, 'median_ms': 1.0}])
    assert fit == {'a_ms': None, 'b_us_per_sample_step': None, 'r2': None,
                   'max_rel_error': None}


@pytest.mark.parametrize('slope', [0.004, 0.0011, 0.02])
def test_k_search_finds_the_largest_fitting_multiple(slope):
    # ms = 1 + slope * K at H = 20; a deliberately wrong fit (2x too cheap) as the start.
    calls = []

    def measure(k):
        calls.append(k)
        return 1.0 + slope * k

    fit = {'a_ms': 1.0, 'b_us_per_sample_step': 0.5 * slope * 1e3 / 20}
    out = bench.search_k_max(measure, 100.0, fit, 20)
    exact = 99.0 / slope
    assert out['k_max'] % bench.KMAX_STEP == 0
    assert out['k_max'] <= exact
    assert out['median_ms'] <= 100.0
    # Within the search's 5 % resolution of the true answer, in at most KMAX_TRIES timings.
    assert out['k_max'] >= 0.95 * exact - bench.KMAX_STEP
    assert len(calls) <= bench.KMAX_TRIES
    assert out['predicted_k'] == pytest.approx(2 * exact)
    assert [k for k, _ in out['tried']] == sorted(set(calls))


def test_k_search_reports_none_when_nothing_fits():
    out = bench.search_k_max(lambda k: 500.0, 100.0,
                             {'a_ms': 400.0, 'b_us_per_sample_step': 1.0}, 20)
    assert out['k_max'] is None and out['median_ms'] is None
    assert out['tried'][0][0] == bench.KMAX_STEP


def test_scaling_tiny_grid(tmp_path, capsys):
    out = tmp_path / 'scaling.json'
    argv = ['--scaling', '--device', 'cpu', '--planner-k', '50,2000', '--planner-h', '4,16',
            '--controller-k', '20,160', '--controller-h', '2,4', '--repeats', '3',
            '--warmup', '1', '--budget-ms', '2', '--kmax-horizon', '4', '--json', str(out)]
    assert bench.main(argv) == 0
    printed = capsys.readouterr().out
    assert 'planner StormPlanner.optimize on cpu' in printed
    assert 'controller EnergyController.step on cpu' in printed
    assert 'fit ms = a + b*K*H' in printed
    s = json.loads(out.read_text())['scaling']
    assert s['devices'] == ['cpu'] and s['threads'] == 1
    assert s['repeats'] == {'planner': 3, 'controller': 3 * bench.CONTROLLER_FACTOR}
    for part, ks, hs in (('planner', (50, 2000), (4, 16)), ('controller', (20, 160), (2, 4))):
        entry = s[part]['cpu']
        cells = {(r['K'], r['H']): r for r in entry['rows']}
        assert set(cells) == {(k, h) for k in ks for h in hs}
        for (k, h), r in cells.items():
            assert r['median_ms'] > 0 and r['p90_ms'] >= r['median_ms']
            assert r['us_per_sample_step'] == pytest.approx(1e3 * r['median_ms'] / (k * h))
            assert r['n'] == s['repeats'][part]
            assert r['cpu_median_ms'] > 0
        assert set(entry['fit']) == {'a_ms', 'b_us_per_sample_step', 'r2', 'max_rel_error'}
    # Only the extreme planner cells: 160x the sample-steps, ~10x the time.
    p = {(r['K'], r['H']): r['median_ms'] for r in s['planner']['cpu']['rows']}
    assert p[(2000, 16)] > p[(50, 4)]
    km = s['planner']['cpu']['k_max']
    assert km['horizon'] == 4 and km['budget_ms'] == 2.0
    assert 1 <= len(km['tried']) <= bench.KMAX_TRIES
    if km['k_max'] is not None:
        assert km['median_ms'] <= 2.0
        assert [km['k_max'], km['median_ms']] in km['tried']


def test_scaling_rejects_cuda_without_gpu(capsys):
    if bench.cuda_devices():
        pytest.skip('a CUDA device is present')
    with pytest.raises(SystemExit) as exc:
        bench.main(['--scaling', '--device', 'cuda'])
    assert exc.value.code == 2
    assert 'torch sees no CUDA device' in capsys.readouterr().err


def test_scaling_list_arguments_are_checked(capsys):
    with pytest.raises(SystemExit):
        bench.main(['--scaling', '--planner-k', '100,abc'])
    assert 'not a comma-separated list of integers' in capsys.readouterr().err
