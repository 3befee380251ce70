"""scripts/mutate.sh stays meaningful: every deliberate bug still applies to the current core.

The mutation run itself takes minutes (docs/testing.md); this only checks, in well under a
second, that each patch matches its file exactly once and still compiles, so a refactor of
``hmppi_ros/core`` cannot silently turn the table into a list of bugs that were never applied,
and that a patch that does not match makes the script fail loudly.
"""

import os
from pathlib import Path
import shutil
import subprocess
import sys

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / 'scripts' / 'mutate.sh'
# The deliberate bugs issue 16 asks for, by id.
REQUIRED = ('eq1_sign', 'no_discount', 'no_shift', 'argmax', 'projection_unclamped')


def mutate(*args):
    env = dict(os.environ, HMPPI_VENV=sys.prefix)
    return subprocess.run(['bash', str(SCRIPT), *args], cwd=ROOT, env=env, text=True,
                          stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                          stdin=subprocess.DEVNULL, timeout=120)


def listed():
    """``{id: file}`` of the script's mutations, from ``--list``."""
    p = mutate('--list')
    assert p.returncode == 0, p.stdout
    out = {}
    for line in p.stdout.splitlines():
        if line and not line.startswith(' '):
            name, path = line.split()
            out[name] = path
    return out


def test_every_patch_applies_exactly_once_to_the_current_source():
    mutations = listed()
    assert set(REQUIRED) <= set(mutations), mutations
    assert all(path.startswith('hmppi_ros/core/') for path in mutations.values()), mutations
    p = mutate('--check')
    assert p.returncode == 0, p.stdout
    for name, path in mutations.items():
        assert f'ok      {name:<22} {path}' in p.stdout, p.stdout
    assert f'{len(mutations)} of {len(mutations)} patches apply exactly once' in p.stdout


def test_a_patch_that_does_not_match_fails_loudly(tmp_path):
    mutations = listed()
    for path in set(mutations.values()):
        (tmp_path / path).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(ROOT / path, tmp_path / path)
    mppi = tmp_path / 'hmppi_ros/core/mppi.py'
    text = mppi.read_text()
    # A refactor renames the shift call (no match) and duplicates the softmax line (two).
    text = text.replace('op = ts.operator(elapsed)', 'op = ts.operator(seconds)')
    text += '\n# w = torch.softmax(total / self._neg_beta, dim=0)\n'
    mppi.write_text(text)
    p = mutate('--check', '--src', str(tmp_path))
    assert p.returncode == 1, p.stdout
    assert 'FAILED  no_shift' in p.stdout and '0 times' in p.stdout, p.stdout
    assert 'FAILED  argmax' in p.stdout and '2 times' in p.stdout, p.stdout
    assert 'ok      no_discount' in p.stdout, p.stdout
    # A full run refuses to start on such a tree instead of reporting a table.
    p = mutate('--only', 'no_shift', '--src', str(tmp_path))
    assert p.returncode == 1 and 'does not apply' in p.stdout, p.stdout
    assert '| mutation |' not in p.stdout
