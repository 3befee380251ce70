"""Packaging: colcon builds and installs the package; layers import only downward."""

import ast
from pathlib import Path
import shutil
import subprocess
import sys

import pytest

ROOT = Path(__file__).resolve().parents[1]


def imports_of(path):
    tree = ast.parse(path.read_text())
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(a.name.split('.')[0] for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module.split('.')[0])
    return names


@pytest.mark.parametrize('layer, forbidden', [
    ('core', {'rclpy', 'pybullet'}),
    ('sim', {'rclpy'}),
])
def test_layers_import_downward_only(layer, forbidden):
    files = sorted((ROOT / 'hmppi_ros' / layer).glob('*.py'))
    assert files
    for f in files:
        bad = imports_of(f) & forbidden
        assert not bad, f'{f.relative_to(ROOT)} imports {bad}'
    if layer == 'core':
        for f in files:
            text = f.read_text()
            assert 'hmppi_ros.sim' not in text and 'from ..sim' not in text, f


def test_colcon_build_installs_package(tmp_path):
    colcon = shutil.which('colcon') or str(Path(sys.executable).parent / 'colcon')
    if not Path(colcon).exists():
        pytest.skip('colcon not installed')
    ws = tmp_path / 'ws'
    src = ws / 'src' / 'hmppi_ros'
    src.parent.mkdir(parents=True)
    ignore = shutil.ignore_patterns('.venv', '.git', 'build', 'install', 'log', 'results',
                                    '__pycache__', '*.egg-info')
    shutil.copytree(ROOT, src, ignore=ignore)
    proc = subprocess.run([colcon, 'build', '--event-handlers', 'console_direct-'], cwd=ws,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    share = ws / 'install' / 'hmppi_ros' / 'share' / 'hmppi_ros'
    assert (share / 'package.xml').is_file()
    assert (share / 'config' / 'fixed_base.yaml').is_file()
    assert (share / 'config' / 'mobile_base.yaml').is_file()
    marker = ws / 'install' / 'hmppi_ros' / 'share' / 'ament_index' / 'resource_index'
    assert (marker / 'packages' / 'hmppi_ros').is_file()
    lib = ws / 'install' / 'hmppi_ros' / 'lib' / 'hmppi_ros'
    for exe in ('hmppi_sim', 'hmppi_planner', 'hmppi_controller', 'hmppi'):
        assert (lib / exe).is_file(), f'{exe} not installed in lib/hmppi_ros'
