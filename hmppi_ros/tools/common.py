"""What the ``hmppi`` subcommands share: exit codes, message classes by name, the status line.

Kept apart from :mod:`hmppi_ros.tools.cli` (which dispatches to ``view``, ``record``, ...) so
those modules import these helpers without importing the dispatcher back.
"""

import importlib
import math
import os

EXIT_OK, EXIT_FAIL, EXIT_TIMEOUT, EXIT_CRASH = 0, 1, 2, 3


def message_class(type_name):
    """Import a message class from ``pkg/msg/Name`` (or ``pkg/Name``).

    :param type_name: ROS type string
    """
    parts = type_name.split('/')
    if len(parts) == 2:
        parts = [parts[0], 'msg', parts[1]]
    pkg, kind, name = parts
    return getattr(importlib.import_module(f'{pkg}.{kind}'), name)


def absolute(topic):
    """Return the absolute topic name (``joint_states`` -> ``/joint_states``).

    :param topic: relative or absolute name
    """
    return topic if topic.startswith('/') else '/' + topic


def rpy_quat(rpy):
    """Return the xyzw quaternion of a roll, pitch, yaw triple (rad).

    :param rpy: three angles
    """
    from ..core.rotations import rpy_to_quat
    return rpy_to_quat(*rpy)


def _domain_hint():
    return (f'ROS_DOMAIN_ID={os.environ.get("ROS_DOMAIN_ID", "0 (unset)")}, '
            f'ROS_AUTOMATIC_DISCOVERY_RANGE='
            f'{os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "(unset)")}')


def _fmt(v, spec, unit=''):
    return '-' if not isinstance(v, (int, float)) or isinstance(v, bool) \
        else f'{v:{spec}}{unit}'


def status_line(diag):
    """Format the one-line status from the latest ``{status name: values}``.

    :param diag: merged :func:`hmppi_ros.msgs.diagnostics_dict` output
    """
    sim = next((v for k, v in diag.items() if k.startswith('hmppi_sim')), {})
    plan = next((v for k, v in diag.items() if k.startswith('hmppi_planner')), {})
    ctrl = next((v for k, v in diag.items() if k.startswith('hmppi_controller')), {})
    reached = plan.get('goal_reached')
    parts = [
        f't {_fmt(sim.get("sim_time_s"), ".1f", " s")}',
        f'EE err {_fmt(plan.get("position_error_m"), ".4f", " m")} '
        f'{_fmt(plan.get("orientation_error_rad"), ".3f", " rad")}',
        f'sim RTF {_fmt(sim.get("real_time_factor"), ".2f")} '
        f'{_fmt(sim.get("step_rate_hz"), ".0f", " Hz")}',
        f'ctrl {_fmt(ctrl.get("rate_hz"), ".0f", " Hz")} '
        f'{_fmt(ctrl.get("compute_ms_p50"), ".1f", " ms")}',
        f'plan {_fmt(plan.get("rate_hz"), ".1f", " Hz")} '
        f'{_fmt(plan.get("compute_ms_p50"), ".0f", " ms")}',
        'goal ' + ('reached' if reached is True else '-' if reached is None else 'pending'),
    ]
    # With a world (DESIGN §7): physics steps in forbidden contact and the nearest approach.
    if sim.get('obstacles'):
        clear = sim.get('min_clearance_m')
        near = ('-' if not isinstance(clear, (int, float)) or math.isinf(clear)
                else f'{100.0 * clear:.1f} cm')
        parts.append(f'collisions {_fmt(sim.get("collisions"), "d")}, clearance {near}')
    return ' | '.join(parts)
