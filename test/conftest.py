"""Shared test setup: one torch thread, seeded randomness, and the ROS test fixtures.

ROS tests start real processes (:class:`~hmppi_ros.stack.launch.Stack`) in a leased, isolated
ROS_DOMAIN_ID with localhost discovery. The lease range is ``HMPPI_TEST_DOMAINS`` (``LO-HI``,
default ``95-101``, outside test.sh's 5-94 for the test process itself); the exported
ROS_DOMAIN_ID is never leased, so a stack never cross-talks with the test's own nodes.

Fixtures: ``domains`` (``{'domain_range', 'exclude'}`` for Stack / DomainLease),
``start_stack`` (factory: ``start_stack(config='fixed', nodes=ALL_NODES, overrides=None)`` ->
``(stack, observer)``; on teardown every node must exit 0), ``stack`` (the fixed-base three
nodes), ``sim`` (``hmppi_sim`` alone). Helpers (``from conftest import ...``):
:func:`exclude_ids`, :func:`type_name`, :func:`latest_status`, :func:`merged_diagnostics`,
:data:`ROOT`, :data:`DOMAIN_RANGE`, :data:`ALL_NODES`.
"""

import os
from pathlib import Path
import random

import numpy as np
import pytest
import torch

ROOT = Path(__file__).resolve().parents[1]
ALL_NODES = ('sim', 'planner', 'controller')


def _domain_range(text):
    lo, _, hi = text.partition('-')
    return int(lo), int(hi or lo)


DOMAIN_RANGE = _domain_range(os.environ.get('HMPPI_TEST_DOMAINS', '95-101'))


@pytest.fixture(autouse=True)
def _seed_everything():
    torch.set_num_threads(1)
    random.seed(0)
    np.random.seed(0)
    torch.manual_seed(0)
    yield


# --------------------------------------------------------------------------------------------
# ROS helpers.

def exclude_ids():
    """Return the domain ids a lease must skip: the exported ROS_DOMAIN_ID, if any."""
    env = os.environ.get('ROS_DOMAIN_ID')
    return [int(env)] if env and env.isdigit() else []


def type_name(cls):
    """Return ``pkg/msg/Name`` of a message class (as ``get_topic_names_and_types`` lists it).

    :param cls: a message class
    """
    return f'{cls.__module__.split(".")[0]}/msg/{cls.__name__}'


def merged_diagnostics(arrays):
    """Return ``{status name: values}`` over recorded DiagnosticArrays, newest winning per key.

    Per key, not per status: a node's last report (e.g. sent while it shuts down, its compute
    window empty) does not hide the figures of the reports before it.

    :param arrays: ``diagnostic_msgs/DiagnosticArray`` messages, oldest first
    """
    from hmppi_ros.ros import msgs
    out = {}
    for a in arrays:
        for name, values in msgs.diagnostics_dict(a).items():
            out.setdefault(name, {}).update(values)
    return out


def latest_status(arrays, name):
    """Return the newest values of the status ``name`` (e.g. ``hmppi_sim: physics``) or None.

    :param arrays: recorded DiagnosticArrays, oldest first
    :param name: status name
    """
    from hmppi_ros.ros import msgs
    for a in reversed(arrays):
        d = msgs.diagnostics_dict(a)
        if name in d:
            return d[name]
    return None


# --------------------------------------------------------------------------------------------
# ROS fixtures.

@pytest.fixture
def domains():
    """Keyword arguments for a Stack or DomainLease: the test range, minus our own domain."""
    return {'domain_range': DOMAIN_RANGE, 'exclude': exclude_ids()}


@pytest.fixture
def start_stack(tmp_path, domains):
    """Return ``f(config='fixed', nodes=ALL_NODES, overrides=None) -> (stack, observer)``.

    Each call starts the nodes with ``config`` (``fixed``, ``mobile``, ``iiwa`` or a file) as
    their params file, logs under ``tmp_path``, and an Observer in the stack's domain. On
    teardown the observers close and every stack stops; each node must exit 0 (SIGTERM is a
    clean stop, through the node's finally block).
    """
    from hmppi_ros.core.config import config_path
    from hmppi_ros.stack.launch import Observer, Stack
    made = []

    def start(config='fixed', nodes=ALL_NODES, overrides=None):
        s = Stack(config_path(config), tmp_path / f'stack{len(made)}', nodes=nodes,
                  overrides=overrides, domain_range=domains['domain_range'],
                  exclude=domains['exclude'])
        s.start()
        try:
            obs = Observer(s.domain_id)
        except Exception:
            s.stop()
            raise
        made.append((s, obs))
        return s, obs

    yield start
    failures = []
    for s, obs in made:
        obs.close()
        codes = s.stop()
        if any(code != 0 for code in codes.values()):
            failures.append(f'{codes}\n{s.logs()}')
    assert not failures, '\n'.join(failures)


@pytest.fixture
def stack(start_stack):
    """The fixed-base three-node stack and an observer: ``(stack, observer)``."""
    return start_stack('fixed')


@pytest.fixture
def sim(start_stack):
    """``hmppi_sim`` alone (fixed base) and an observer: ``(stack, observer)``."""
    return start_stack('fixed', nodes=('sim',))
