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


# Layers, lowest first: a module may import its own layer and the layers before it, never one
# after it (DESIGN §2). `stack` (process launcher, domains) sits below both `tools` and
# `experiments` so neither has to import the other for it.
LAYERS = ['core', 'sim', 'ros', 'stack', 'experiments', 'tools']
FORBIDDEN_THIRD_PARTY = {'core': {'rclpy', 'pybullet'}, 'sim': {'rclpy'}}


def package_imports(path):
    """Return the hmppi_ros layers a module imports (absolute or relative, any depth)."""
    rel = path.relative_to(ROOT / 'hmppi_ros').parts
    here = list(rel[:-1])
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = here[:len(here) - node.level + 1] if node.level > 1 else list(here)
                mod = base + (node.module.split('.') if node.module else [])
                if not mod:      # `from .. import x` at the package root: x is the layer
                    mod = [a.name for a in node.names]
                    found.update(mod)
                    continue
            elif node.module and node.module.startswith('hmppi_ros.'):
                mod = node.module.split('.')[1:]
            else:
                continue
            if mod:
                found.add(mod[0])
        elif isinstance(node, ast.Import):
            for a in node.names:
                if a.name.startswith('hmppi_ros.'):
                    found.add(a.name.split('.')[1])
    return found


def layer_files():
    return sorted((ROOT / 'hmppi_ros').rglob('*.py'))


def test_every_module_sits_in_a_layer():
    stray = [str(f.relative_to(ROOT)) for f in layer_files()
             if f.parent != ROOT / 'hmppi_ros'
             and f.relative_to(ROOT / 'hmppi_ros').parts[0] not in LAYERS]
    assert not stray, f'modules outside the layers {LAYERS}: {stray}'


@pytest.mark.parametrize('layer', LAYERS)
def test_layers_import_downward_only(layer):
    files = sorted((ROOT / 'hmppi_ros' / layer).rglob('*.py'))
    assert files
    allowed = set(LAYERS[:LAYERS.index(layer) + 1])
    forbidden = FORBIDDEN_THIRD_PARTY.get(layer, set())
    for f in files:
        bad = imports_of(f) & forbidden
        assert not bad, f'{f.relative_to(ROOT)} imports {bad}'
        up = package_imports(f) - allowed
        assert not up, f'{f.relative_to(ROOT)} imports the higher layer(s) {sorted(up)}'


def test_import_check_catches_an_upward_import(tmp_path):
    """The checker itself: a relative import of a higher layer is reported."""
    probe = ROOT / 'hmppi_ros' / 'core' / '_probe_upward.py'
    try:
        probe.write_text('from ..ros import msgs\nfrom ..experiments.lockstep import x\n')
        assert package_imports(probe) == {'ros', 'experiments'}
    finally:
        probe.unlink()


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
