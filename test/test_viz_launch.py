"""launch/hmppi.launch.py: compiles, starts the three node executables, is installed to share/.

PyPI has no ``launch`` (DESIGN §6), so here it is checked as source; where ``launch_ros`` is
importable (a full ROS install) the description is also built.
"""

import ast
import importlib.util
from pathlib import Path
import py_compile
import re

import pytest

ROOT = Path(__file__).resolve().parents[1]
LAUNCH = ROOT / 'launch' / 'hmppi.launch.py'


def console_scripts():
    text = (ROOT / 'setup.py').read_text()
    return set(re.findall(r"'(\w+) = hmppi_ros\.ros\.\w+:main'", text))


def test_launch_file_compiles(tmp_path):
    py_compile.compile(str(LAUNCH), cfile=str(tmp_path / 'launch.pyc'), doraise=True)


def test_launch_file_names_the_three_node_executables():
    tree = ast.parse(LAUNCH.read_text())
    found = None
    for node in ast.walk(tree):
        if isinstance(node, ast.Assign) and any(getattr(t, 'id', '') == 'EXECUTABLES'
                                                for t in node.targets):
            found = ast.literal_eval(node.value)
    assert found is not None, 'EXECUTABLES not found'
    assert set(found) == console_scripts() == {'hmppi_sim', 'hmppi_planner',
                                               'hmppi_controller'}
    names = {n.name for n in ast.walk(tree) if isinstance(n, ast.FunctionDef)}
    assert 'generate_launch_description' in names


def test_setup_installs_the_launch_folder():
    assert "('share/' + package_name + '/launch', glob('launch/*.py'))" in \
        (ROOT / 'setup.py').read_text()


@pytest.mark.skipif(importlib.util.find_spec('launch_ros') is None,
                    reason='no launch_ros (not on PyPI): a full ROS install builds it')
def test_launch_description_builds():
    spec = importlib.util.spec_from_file_location('hmppi_launch', LAUNCH)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    assert mod.generate_launch_description().entities
