"""ROS parameters from the config dataclasses: declare, read back, validate on set.

The dataclasses in :mod:`hmppi_ros.core.config` are the single source of parameter names,
types, defaults, units and ranges; this module only maps them onto rclpy. Every parameter is
typed (its default fixes the ROS type). Parameters a node can apply while running are listed as
``live``; all others are declared read-only, so a runtime ``set`` is refused with a reason
instead of silently doing nothing.
"""

import array
import copy

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rcl_interfaces.msg import SetParametersResult
from rclpy.exceptions import ParameterException
from rclpy.parameter import Parameter

from . import validation
from ..core import config as cfgmod


def descriptor(spec, read_only=False):
    """Build the ``ParameterDescriptor`` of one config field.

    :param spec: :class:`~hmppi_ros.core.config.ParamSpec`
    :param read_only: refuse changes after declaration
    """
    # A robot-derived list (default [], filled from the description) would be typed BYTE_ARRAY
    # by rclpy, which then refuses a double array override: leave its type open; our check_value
    # and validate do the typing.
    d = ParameterDescriptor(description=spec.describe(), read_only=read_only,
                            dynamic_typing=bool(spec.kind is list and spec.from_robot))
    d.additional_constraints = _constraints(spec)
    # ROS ranges need both ends; scalar fields with both bounds get one so that tools show it
    # and rclpy enforces it too. Open-ended bounds are enforced by our on-set callback.
    if spec.lo is not None and spec.hi is not None:
        if spec.kind is float:
            d.floating_point_range = [FloatingPointRange(
                from_value=float(spec.lo), to_value=float(spec.hi), step=0.0)]
        elif spec.kind is int:
            d.integer_range = [IntegerRange(from_value=int(spec.lo), to_value=int(spec.hi),
                                            step=1)]
    return d


def _constraints(spec):
    parts = []
    if spec.length is not None:
        parts.append(f'exactly {spec.length} values')
    if spec.kind is list and (spec.lo is not None or spec.hi is not None):
        parts.append(f'each in [{spec.lo}, {spec.hi}]')
    if spec.choices:
        parts.append('one of ' + ', '.join(map(str, spec.choices)))
    return '; '.join(parts)


def plain(value):
    """Turn rclpy parameter values (``array.array``, tuples) into plain Python values.

    :param value: a parameter value as rclpy returns it
    """
    if isinstance(value, (array.array, tuple)):
        return list(value)
    if hasattr(value, 'tolist'):
        return value.tolist()
    return value


def _is_float_spec(spec):
    if spec.kind is float:
        return True
    return spec.kind is list and not (spec.default and isinstance(spec.default[0], str))


class ParamBinder:
    """Declares a config dataclass as ROS parameters and keeps an instance in sync.

    :param node: the rclpy node
    :param cls: config dataclass type (``SimConfig``, ``PlannerConfig``, ...)
    :param live: dotted names that may change at runtime (others are read-only)
    :param on_change: optional ``f(names)`` called after accepted runtime changes
    """

    def __init__(self, node, cls, live=(), on_change=None):
        self.node = node
        self.cls = cls
        self.live = set(live)
        self.on_change = on_change
        self.specs = {s.name: s for s in cfgmod.param_specs(cls)}
        unknown = self.live - set(self.specs)
        if unknown:
            raise ValueError(f'live parameters not in {cls.__name__}: {sorted(unknown)}')
        self._declaring = True
        self._coerce_int_overrides()
        node.add_on_set_parameters_callback(self._on_set)
        for name, spec in self.specs.items():
            try:
                node.declare_parameter(name, spec.default,
                                       descriptor(spec, read_only=name not in self.live))
            except ParameterException as exc:
                # One line naming node and key; the caller exits non-zero without a traceback.
                raise cfgmod.ConfigError(f'node {node.get_fully_qualified_name()}: '
                                         f'{validation.parameter_error(name, exc)}') from None
        self._declaring = False
        self._check_unknown_overrides()
        self.config = self.read()
        node.add_post_set_parameters_callback(self._post_set)

    def _check_unknown_overrides(self):
        """Refuse parameters given for this node that it does not have (typos, old names).

        rclpy silently ignores an override nobody declares, so ``-p rtae:=100.0`` would run
        with the default rate; the YAML loader of the lock-step runner refuses the same file.

        :raises ConfigError: naming each unknown key, with the closest known name
        """
        overrides = getattr(self.node, '_parameter_overrides', None)
        if not isinstance(overrides, dict):
            return
        declared = set(self.specs) | set(self.node._parameters)
        unknown = validation.unknown_parameters(overrides, declared)
        if unknown:
            raise cfgmod.ConfigError(validation.describe_unknown(
                unknown, self.node.get_fully_qualified_name()))

    def _coerce_int_overrides(self):
        """Accept ``rate: 200`` for a double parameter (a common YAML slip) as ``200.0``.

        rclpy would otherwise refuse the node outright with a type error; the value is exact, so
        we convert it and log a note. Non-numeric mismatches still fail at declaration.
        """
        overrides = getattr(self.node, '_parameter_overrides', None)
        if not isinstance(overrides, dict):
            return
        for name, spec in self.specs.items():
            p = overrides.get(name)
            if p is None or not _is_float_spec(spec):
                continue
            if p.type_ == Parameter.Type.INTEGER and spec.kind is float:
                overrides[name] = Parameter(name, Parameter.Type.DOUBLE, float(p.value))
            elif p.type_ == Parameter.Type.INTEGER_ARRAY:
                overrides[name] = Parameter(name, Parameter.Type.DOUBLE_ARRAY,
                                            [float(v) for v in p.value])
            else:
                continue
            self.node.get_logger().info(f'parameter "{name}": integer value read as double')

    def read(self):
        """Read every declared parameter back into a new, validated config instance.

        :raises ConfigError: a value is out of range or inconsistent
        """
        obj = self.cls()
        source = f'node {self.node.get_fully_qualified_name()}'
        for name, spec in self.specs.items():
            value = plain(self.node.get_parameter(name).value)
            cfgmod.set_param(obj, name, cfgmod.check_value(spec, value, source))
        cfgmod.validate(obj, source)
        return obj

    def _on_set(self, params):
        """Validate each value with the config rules; reject the whole set with the reason."""
        candidate = None if self._declaring else copy.deepcopy(self.config)
        for p in params:
            spec = self.specs.get(p.name)
            if spec is None:
                continue  # use_sim_time and other rclpy-owned parameters
            try:
                value = cfgmod.check_value(spec, plain(p.value), 'set')
                if candidate is not None:
                    cfgmod.set_param(candidate, p.name, value)
            except cfgmod.ConfigError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
        if candidate is not None:
            try:
                cfgmod.validate(candidate, 'set')
            except cfgmod.ConfigError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _post_set(self, params):
        if self._declaring:
            return
        names = []
        for p in params:
            spec = self.specs.get(p.name)
            if spec is None:
                continue
            cfgmod.set_param(self.config, p.name, cfgmod.check_value(spec, plain(p.value)))
            names.append(p.name)
        if names and self.on_change is not None:
            self.on_change(names)


def declare_config(node, cls, live=(), on_change=None):
    """Declare ``cls``'s parameters on ``node`` and return ``(config, binder)``.

    :param node: the rclpy node
    :param cls: config dataclass type
    :param live: dotted names that may change at runtime
    :param on_change: optional ``f(names)`` called after accepted runtime changes
    """
    binder = ParamBinder(node, cls, live, on_change)
    return binder.config, binder


def default_sim_time(node):
    """Turn ``use_sim_time`` on unless the command line or a params file set it.

    The planner and controller follow the sim's ``/clock`` by default, so a bare
    ``hmppi_planner`` works without a params file; an explicit ``use_sim_time:=false`` wins.

    :param node: the rclpy node
    """
    overrides = getattr(node, '_parameter_overrides', {}) or {}
    if 'use_sim_time' not in overrides:
        node.set_parameters([Parameter('use_sim_time', Parameter.Type.BOOL, True)])
