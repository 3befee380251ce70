"""Every ``hmppi`` subcommand and every ``scripts/*.sh`` prints its help and exits 0.

The subcommands are read from the ``hmppi`` parser itself, so a new one is covered without
editing this file; the scripts are every ``scripts/*.sh``. Help must be cheap: each run gets an
empty ``HMPPI_LOG_DIR`` that must stay empty (``scripts/run.sh`` makes its run folder there as
soon as it starts anything). There is no wall-clock bound on a loaded machine: only a hang
guard.
"""

import argparse
import os
from pathlib import Path
import re
import subprocess
import sys

import pytest

from hmppi_ros.tools import cli

ROOT = Path(__file__).resolve().parents[1]
SCRIPTS = sorted((ROOT / 'scripts').glob('*.sh'))
USAGE = re.compile(r'^\s*usage:', re.IGNORECASE | re.MULTILINE)
# A hang guard only (importing torch and rclpy beside a CPU hog can take a minute).
HANG_S = 600.0


def subcommands():
    """Names of the ``hmppi`` subcommands, as the parser knows them."""
    parser = cli.build_parser()
    subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    assert len(subs) == 1
    return sorted(subs[0].choices)


def run_help(cmd, tmp_path):
    """Run ``cmd`` with a private log folder; return the completed process."""
    logs = tmp_path / 'logs'
    logs.mkdir()
    env = dict(os.environ, HMPPI_LOG_DIR=str(logs), HMPPI_VENV=sys.prefix,
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', PYTHONUNBUFFERED='1')
    p = subprocess.run(cmd, cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                       text=True, timeout=HANG_S, stdin=subprocess.DEVNULL)
    assert not any(logs.iterdir()), f'{cmd} started something: {list(logs.iterdir())}'
    return p


def check(p, what):
    text = p.stdout
    assert p.returncode == 0, f'{what}: exit {p.returncode}\n{text}'
    assert 'Traceback (most recent call last)' not in text, f'{what}:\n{text}'
    assert USAGE.search(text), f'{what}: no usage line\n{text}'


def test_the_parser_lists_the_known_subcommands():
    # The discovery itself: a rename or a lost registration shows here first.
    names = subcommands()
    for name in ('topics', 'echo', 'goal', 'push', 'status', 'domain', 'bench', 'experiment',
                 'soak', 'faults'):
        assert name in names, names


def test_hmppi_help(tmp_path):
    p = run_help([sys.executable, '-m', 'hmppi_ros.tools.cli', '--help'], tmp_path)
    check(p, 'hmppi --help')
    for name in subcommands():
        assert name in p.stdout, f'{name} missing from hmppi --help\n{p.stdout}'


@pytest.mark.parametrize('name', subcommands())
def test_subcommand_help(name, tmp_path):
    p = run_help([sys.executable, '-m', 'hmppi_ros.tools.cli', name, '--help'], tmp_path)
    check(p, f'hmppi {name} --help')
    # The subcommand's own usage, not the top-level one.
    assert re.search(rf'usage: hmppi {name}\b', p.stdout, re.IGNORECASE), p.stdout


def test_goal_help_names_the_position():
    # The crash of 571870a: a tuple metavar on a positional broke the help formatter.
    text = cli.build_parser()._subparsers._group_actions[0].choices['goal'].format_help()
    assert re.search(r'\bX Y Z\b', text), text


@pytest.mark.parametrize('script', SCRIPTS, ids=[s.name for s in SCRIPTS])
def test_script_help(script, tmp_path):
    p = run_help(['bash', str(script), '--help'], tmp_path)
    check(p, f'{script.name} --help')
