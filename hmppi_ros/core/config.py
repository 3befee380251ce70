"""Configuration dataclasses shared by the nodes, the lock-step runner and the tests.

One dataclass per component. Each field carries its ROS parameter description, unit and valid
range in ``metadata``; nested dataclasses become dotted ROS parameter names (``pose.weight``).
The YAML files use the ROS ``node_name: ros__parameters:`` form, so the same file feeds
``--ros-args --params-file`` and :func:`load_config`.
"""

from dataclasses import dataclass, field, fields, is_dataclass, MISSING
import math
from pathlib import Path
import typing

import yaml

from .description import config_dir, ConfigError, load_robot, robot_names

__all__ = ['ConfigError', 'config_dir', 'config_path', 'ControllerConfig', 'from_params',
           'load_all', 'load_config', 'PlannerConfig', 'robot_of', 'SimConfig', 'validate']

DEVICES = ('cpu', 'cuda', 'auto')
DTYPES = ('float32', 'float64')
PD_SPACES = ('acceleration', 'torque')
# Node config files by robot name; any other name maps to config/<name>.yaml.
_CONFIG_FILES = {'fixed': 'fixed_base.yaml', 'mobile': 'mobile_base.yaml'}


def param(default, description, unit='', lo=None, hi=None, choices=None, length=None):
    """Declare a config field with its ROS parameter metadata.

    :param default: default value (lists are copied per instance)
    :param description: one line shown by ``ros2 param describe``
    :param unit: physical unit, shown in the description
    :param lo: inclusive lower bound for numbers (every element for lists)
    :param hi: inclusive upper bound for numbers (every element for lists)
    :param choices: allowed values for strings (every element for string lists)
    :param length: required list length
    """
    meta = {'description': description, 'unit': unit, 'lo': lo, 'hi': hi,
            'choices': choices, 'length': length}
    if isinstance(default, list):
        return field(default_factory=lambda: list(default), metadata=meta)
    return field(default=default, metadata=meta)


def robot_param(source, description, unit='', lo=None, hi=None, per_joint=True, length=None,
                kind=list):
    """Declare a field whose default comes from the robot description (empty: from the robot).

    The default is ``[]`` (``''`` for strings): :func:`complete` fills it from the config's
    ``robot``. A list given explicitly must hold one value per arm joint (``per_joint``) or
    ``length`` values; :func:`complete` checks it against the robot and names the key.

    :param source: a :class:`~hmppi_ros.core.description.RobotDescription` attribute name
        (``ready_q``, ``kp``, ...), a float (that value on every joint), or a callable
        ``f(robot) -> value``
    :param description: one line shown by ``ros2 param describe``
    :param unit: physical unit
    :param lo: inclusive lower bound of every element
    :param hi: inclusive upper bound of every element
    :param per_joint: one value per arm joint
    :param length: fixed list length when not per joint
    :param kind: ``list`` or ``str``
    """
    if callable(source):
        fill, doc = source, 'the robot description'
    elif isinstance(source, str):
        def fill(robot):
            v = getattr(robot, source)
            return v if isinstance(v, str) else [float(x) for x in v]
        doc = f'the robot description\'s {source}'
    else:
        value = float(source)

        def fill(robot):
            return [value] * robot.n_joints
        doc = f'{value:g} on every joint'
    meta = {'description': f'{description}; empty: {doc}', 'unit': unit, 'lo': lo, 'hi': hi,
            'choices': None, 'length': length, 'robot': fill, 'per_joint': per_joint}
    if kind is str:
        return field(default='', metadata=meta)
    return field(default_factory=list, metadata=meta)


def _base_velocity(robot):
    return [float(v) for v in robot.base.max_velocity] if robot.base is not None else [0.0] * 3


def section(cls):
    """Declare a nested config section (a dataclass with its own defaults).

    :param cls: the dataclass type of the section
    """
    return field(default_factory=cls, metadata={'section': True})


# --------------------------------------------------------------------------------------------
# Cost-term sections (eq. numbers refer to the report).

@dataclass
class PoseCostConfig:
    """End-effector pose cost, eq. 20/21: zeta*||I - R_g^T R_c|| + xi*||R_g^T (T_c - T_g)||."""

    enabled: bool = param(True, 'use this cost term')
    weight: float = param(1.0, 'overall weight', lo=0.0)
    position_weight: float = param(100.0, 'xi, weight of the position error', '1/m', lo=0.0)
    orientation_weight: float = param(15.0, 'zeta, weight of the rotation error', lo=0.0)


@dataclass
class EquilibriumCostConfig:
    """Joint equilibrium cost, eq. 22: eta*||theta - theta_d||."""

    enabled: bool = param(True, 'use this cost term')
    weight: float = param(0.3, 'eta', '1/rad', lo=0.0)
    posture: list = robot_param('ready_q', 'theta_d, the equilibrium posture', 'rad')
    joint_weights: list = robot_param('posture_weights', 'per-joint weights', lo=0.0)


@dataclass
class BaseGoalCostConfig:
    """Base-to-goal heuristic, eq. 23: phi*||x_reach - x_goal|| (mobile only).

    ``x_reach`` is the point ``standoff`` ahead of the arm base along the base heading, so the
    base comes to a comfortable distance and faces the goal.
    """

    enabled: bool = param(True, 'use this cost term (ignored on a fixed base)')
    weight: float = param(30.0, 'phi', '1/m', lo=0.0)
    standoff: float = param(0.3, 'how far ahead of the arm base, along the base heading, the '
                            'goal should end up (horizontal; the ready pose reaches ~0.31 m)',
                            'm', lo=0.0, hi=2.0)


@dataclass
class JointLimitCostConfig:
    """Soft joint position/velocity limits (STORM's bound cost), linear in the violation."""

    enabled: bool = param(True, 'use this cost term')
    weight: float = param(1000.0, 'weight of the violation', lo=0.0)
    margin: float = param(0.05, 'fraction of each half-range kept free', lo=0.0, hi=0.5)


@dataclass
class StopCostConfig:
    """Brakeability: |qd| must stay below what max_deceleration can stop in the horizon left."""

    enabled: bool = param(True, 'use this cost term')
    weight: float = param(100.0, 'weight of the squared excess velocity', lo=0.0)
    max_deceleration: float = param(1.5, 'deceleration assumed for braking', 'rad/s^2', lo=0.01)


@dataclass
class VelocityCostConfig:
    """Small quadratic joint-velocity damping; stops null-space drift near the goal."""

    enabled: bool = param(True, 'use this cost term')
    weight: float = param(0.01, 'weight of ||qd||^2', 's^2/rad^2', lo=0.0)


@dataclass
class TerminalPoseCostConfig(PoseCostConfig):
    """Eq. 19's terminal cost: the pose cost on the last horizon step (costs/motion.py)."""

    enabled: bool = param(False, 'use this cost term')


@dataclass
class StraightLineCostConfig:
    """Hand distance from the start-to-goal segment in task space (costs/motion.py)."""

    enabled: bool = param(False, 'use this cost term')
    weight: float = param(50.0, 'weight of the distance to the segment', '1/m', lo=0.0)
    min_length: float = param(0.02, 'no cost when the start is this close to the goal', 'm',
                              lo=0.0)


@dataclass
class BaseSmoothnessCostConfig:
    """Base twist change per unit time and yaw rate (mobile; costs/motion.py)."""

    enabled: bool = param(False, 'use this cost term (mobile only)')
    weight: float = param(1.0, 'overall weight', lo=0.0)
    axis_weights: list = param([1.0, 1.0, 0.3], 'weights of the vx, vy, w changes', length=3,
                               lo=0.0)
    yaw_rate_weight: float = param(0.0, 'weight of the squared yaw rate', 's^2/rad^2', lo=0.0)


@dataclass
class ObstacleCostConfig:
    """Robot collision spheres against the world file's obstacles (costs/obstacle.py)."""

    enabled: bool = param(True, 'use this cost term (zero cost while no world_file is set)')
    weight: float = param(1000.0, 'per sphere and metre of intrusion into the margin', '1/m',
                          lo=0.0)
    margin: float = param(0.05, 'clearance below which a sphere costs', 'm', lo=0.0, hi=1.0)
    include_allowed: bool = param(False, 'also keep clear of contact: allowed obstacles '
                                  '(tables a force task touches)')
    linearize: bool = param(False, 'first-order sphere model about the current state '
                            '(c0 + J dq, one numpy pass per re-linearisation instead of a '
                            'batched chain pass): for short horizons only')
    relinearize: float = param(0.02, 'with linearize: re-linearise once a joint is this far '
                               'from the last linearisation point', 'rad', lo=0.0, hi=1.0)
    compile: bool = param(False, 'fuse the distance kernel with torch.compile (needs a C++ '
                          'compiler; compiled when the level is built, seconds on a cold '
                          'cache; falls back to eager if compiling fails)')


@dataclass
class ControllerObstacleCostConfig(ObstacleCostConfig):
    """The controller's obstacle term: linearised (its 2-step, 40 ms rollouts stay close)."""

    linearize: bool = param(True, 'first-order sphere model about the current state (c0 + J '
                            'dq; error ~0.5 m * dq^2, under 2 mm over 40 ms at 1 rad/s)')


@dataclass
class SelfCollisionCostConfig:
    """Sphere pairs of arm links two or more joints apart (costs/obstacle.py)."""

    enabled: bool = param(True, 'use this cost term')
    weight: float = param(1000.0, 'per pair and metre of intrusion into the margin', '1/m',
                          lo=0.0)
    margin: float = param(0.02, 'gap below which a pair costs', 'm', lo=0.0, hi=0.5)
    min_joints: int = param(2, 'pairs whose links are at least this many joints apart', lo=1,
                            hi=20)
    prune_samples: int = param(4096, 'seeded configurations that find the pairs able to meet '
                               'within the joint limits (0: keep all pairs)', lo=0, hi=1000000)


@dataclass
class TrackabilityCostConfig:
    """References the controller can track: acceleration headroom (costs/trackability.py).

    Per step: ``weight * sum_j (max(|qdd_j| - rho_a a_c, 0) / a_c)^2`` (+ the same on the
    velocity against ``rho_v qd_max`` when ``velocity_weight`` > 0) + ``w_c sum_j ((qdd_j -
    qdd_prev_j)^2`` (the change against the incoming plan), ``a_c`` the controller's
    acceleration bound; docs/trackability.md.
    """

    enabled: bool = param(False, 'use this cost term')
    weight: float = param(100.0, 'headroom part: weight of the squared excess over rho_a a_c, '
                          'as a fraction of a_c (0: headroom and velocity parts off)', lo=0.0)
    impedance: str = param('medium', "the controller's impedance preset, whose max_acceleration "
                           'is a_c (match hmppi_controller impedance); empty: max_acceleration',
                           choices=('', 'stiff', 'medium', 'compliant'))
    max_acceleration: float = param(10.0, "a_c when impedance is empty (match hmppi_controller "
                                    'max_acceleration)', 'rad/s^2', lo=0.01)
    acceleration_headroom: float = param(0.8, 'rho_a, share of a_c the reference may use (the '
                                         'rest is left to correct tracking errors)', lo=0.01,
                                         hi=1.0)
    velocity_weight: float = param(0.0, 'weight of the velocity part relative to the '
                                   'acceleration part (0: off)', lo=0.0)
    velocity_headroom: float = param(0.9, 'rho_v, share of qd_max the reference may use',
                                     lo=0.01, hi=1.0)
    window: float = param(0.0, 'score only the steps that start within this time of the state '
                          '(the part the controller tracks before the next plan); 0: all',
                          's', lo=0.0)
    change_weight: float = param(0.0, 'w_c, weight of the squared change of the reference '
                                 'acceleration against the incoming plan (what the controller '
                                 'is tracking now; 0: off)', 's^4/rad^2', lo=0.0)
    change_window: float = param(0.1, 'the change is scored on the steps that start within this '
                                 'time of the state (one planner period); 0: all', 's', lo=0.0)


@dataclass
class CoordinationConfig:
    """Whole-body coordination weighting (ours, DESIGN §5): base when far, arm when near."""

    enabled: bool = param(True, 'use this cost term (mobile only)')
    weight: float = param(1.0, 'weight of the base/arm effort split', lo=0.0)
    reach: float = param(0.75, 'comfortable arm reach from the shoulder', 'm', lo=0.1, hi=2.0)
    sharpness: float = param(10.0, 'slope k of the logistic s = sigma(k (d/reach - 1))', lo=0.1)
    base_effort_weight: float = param(10.0, 'base velocity penalty when the goal is near',
                                      's^2/m^2', lo=0.0)
    arm_effort_weight: float = param(0.5, 'arm velocity penalty when the goal is far',
                                     's^2/rad^2', lo=0.0)


@dataclass
class EnergyCostConfig:
    """Energy (potential-field) cost of Energy-MPPI, eq. 28-31: c = c_q + c_p."""

    enabled: bool = param(True, 'use this cost term')
    weight: float = param(1.0, 'overall weight', lo=0.0)
    path_weight: float = param(200.0, 'weight of c_p, distance to the reference polyline',
                               '1/rad', lo=0.0)
    progress_weight: float = param(1.0, 'weight of c_q, interpolated progress value phi (small: a '
                                   'strong pull outruns the planner in the hierarchy)', lo=0.0)
    velocity_weight: float = param(2.0, 'weight of ||qd - qd_ref||^2 on the nearest segment',
                                   lo=0.0)
    path_smoothing: float = param(0.02, 'epsilon of c_p = sqrt(d^2 + eps^2) - eps (ours): '
                                  'quadratic within eps of the path; 0 is the plain distance',
                                  'rad', lo=0.0)


@dataclass
class TaskPoseCostConfig(PoseCostConfig):
    """The planner's pose cost reused by the controller at a small weight (DESIGN §5)."""

    enabled: bool = param(False, 'use this cost term')
    weight: float = param(0.05, 'overall weight (small: the reference leads)', lo=0.0)


@dataclass
class WipePathCostConfig:
    """The planner's ``wipe_path`` term: per-step stroke targets (core/force.py, issue 12)."""

    enabled: bool = param(True, 'use this cost term')
    weight: float = param(1.0, 'overall weight', lo=0.0)
    position_weight: float = param(100.0, 'xi, hand distance to its per-step target', '1/m',
                                   lo=0.0)
    orientation_weight: float = param(15.0, 'zeta, rotation error to the tool orientation',
                                      lo=0.0)
    base_weight: float = param(100.0, 'mobile: base distance to its per-step target', '1/m',
                               lo=0.0)
    yaw_weight: float = param(100.0, 'mobile: base heading error', '1/rad', lo=0.0)


@dataclass
class ForceControlConfig:
    """The normal force loop of the hybrid eq. 1 while a wipe task runs (core/force.py)."""

    force_kp: float = param(0.5, 'k_p, proportional gain on the force error', 'N/N', lo=0.0)
    force_ki: float = param(5.0, 'k_i, integral gain on the force error', '1/s', lo=0.0)
    integral_limit: float = param(5.0, 'clamp of the integral term', 'N', lo=0.0)
    normal_damping: float = param(40.0, 'd_n, damping along the normal in contact', '1/s',
                                  lo=0.0)
    approach_speed: float = param(0.02, 'v_app, descent speed before the touch', 'm/s',
                                  lo=1e-4, hi=1.0)
    approach_gain: float = param(40.0, 'k_v, gain of the descent velocity loop', '1/s', lo=0.0)
    approach_ki: float = param(400.0, 'k_vi, integral gain of the descent velocity loop',
                               '1/s^2', lo=0.0)
    approach_limit: float = param(10.0, 'clamp of the descent integral', 'm/s^2', lo=0.0)
    touch_threshold: float = param(3.0, 'sensed normal force that counts as a touch', 'N',
                                   lo=1e-3)
    release_threshold: float = param(0.5, 'sensed force below which contact counts as lost',
                                     'N', lo=0.0)
    release_time: float = param(0.05, 'how long below release_threshold means lost', 's',
                                lo=0.0)
    setpoint_ramp: float = param(0.05, 'ramp from the touch force to the task force', 's',
                                 lo=0.0)
    max_force: float = param(60.0, 'cap on the commanded normal force', 'N', lo=1e-3)
    filter_cutoff: float = param(60.0, 'low-pass cutoff on the sensed force', 'Hz', lo=1e-3)
    tilt_bandwidth: float = param(30.0, 'w_R, tool-tilt servo bandwidth near the surface',
                                  'rad/s', lo=0.0)
    integral_band: float = param(3.0, 'the integral runs only within this of the set point',
                                 'N', lo=0.0)

    def validate(self):
        """Check the values; raise ``ValueError`` naming the bad one; return self."""
        for name in ('force_kp', 'force_ki', 'integral_limit', 'normal_damping',
                     'approach_gain', 'release_time', 'setpoint_ramp', 'tilt_bandwidth',
                     'integral_band', 'approach_ki', 'approach_limit'):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise ValueError(f'force control: {name} must be >= 0, got {v!r}')
        for name in ('approach_speed', 'touch_threshold', 'max_force', 'filter_cutoff'):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                raise ValueError(f'force control: {name} must be > 0, got {v!r}')
        if not 0.0 <= self.release_threshold < self.touch_threshold:
            raise ValueError('force control: release_threshold must lie in [0, touch_threshold)')
        return self


@dataclass
class WipeConfig:
    """A wipe task's phases and the node settings while it runs (core/force.WipeSession)."""

    hover_clearance: float = param(0.03, 'tool tip above the table while hovering', 'm',
                                   lo=0.0)
    slow_gap: float = param(0.01, 'tool tip height above the top where the descent slows',
                            'm', lo=0.0)
    touch_speed: float = param(0.01, 'the slow descent speed', 'm/s', lo=1e-4, hi=1.0)
    travel_speed: float = param(0.1, 'speed of the target from the start to the hover point',
                                'm/s', lo=1e-3, hi=2.0)
    hover_tolerance: float = param(0.01, 'hand distance to the hover point that ends the '
                                   'hover', 'm', lo=0.0)
    hover_speed: float = param(0.02, 'hand speed below which the hover counts as settled',
                               'm/s', lo=0.0)
    hover_timeout: float = param(8.0, 'longest hover, if the hand is within hover_reach of '
                                 'the hover point by then', 's', lo=0.0)
    hover_reach: float = param(0.05, 'after hover_timeout the descent starts only this close '
                               'to the hover point (a starved live stack may still be far)',
                               'm', lo=0.0)
    settle_time: float = param(0.5, 'hold at the path start after the touch', 's', lo=0.0)
    end_hold: float = param(0.3, 'hold at the path end before the task ends', 's', lo=0.0)
    end_tolerance: float = param(0.005, 'the task ends once the tool centre is this close to '
                                 'the path end', 'm', lo=0.0)
    end_timeout: float = param(2.0, 'or this long after the reference reached the end', 's',
                               lo=0.0)
    costs: list = param(['wipe_path', 'equilibrium', 'joint_limits', 'stop', 'velocity'],
                        'planner cost list while a task runs')
    desired_blend: float = param(0.05, 'controller desired_blend while a task runs (holds the '
                                 'hand on the motion against sliding friction)', lo=0.0,
                                 hi=1.0)
    planner_temperature: float = param(0.05, 'planner beta while a task runs (the wipe was '
                                       'tuned at the near-greedy 0.05; the fixed config\'s 3.0 '
                                       'for reaching doubled the path error); 0 keeps the '
                                       'planner\'s', lo=0.0)
    planner_noise_std: float = param(0.6, 'planner acceleration noise std on every joint while '
                                     'a task runs (tuned with 0.6); 0 keeps the planner\'s',
                                     'rad/s^2', lo=0.0)
    base_mode: str = param('carriage', 'mobile: carriage (the base follows a schedule from '
                           'the task) or planner (BaseServo on the planner base reference)',
                           choices=('carriage', 'planner'))
    planner_base_noise: list = param([0.05, 0.05, 0.02], 'mobile, base_mode planner: planner '
                                     'base noise std while a task runs', 'm/s, m/s, rad/s',
                                     lo=0.0, length=3)
    base_gain: float = param(2.0, 'mobile: BaseServo P gain', '1/s', lo=0.0)
    base_acceleration: list = param([0.5, 0.5, 1.0], 'mobile: BaseServo rate limits',
                                    'm/s^2, m/s^2, rad/s^2', lo=0.0, length=3)
    tool_length: float = param(0.116, 'nodes: hand frame to the tool centre along the tool '
                               'axis (the lock-step runner measures it; Panda hand 0.116)', 'm',
                               lo=0.0, hi=1.0)
    tool_mass: float = param(1.01, 'nodes: mass below the wrist sensor, removed from '
                             'ft_sensor readings (Panda hand and fingers 1.01)', 'kg', lo=0.0,
                             hi=50.0)


# --------------------------------------------------------------------------------------------
# Component configs.

@dataclass
class PushConfig:
    """Parameters of the ``~/push`` service (Gazebo ApplyLinkWrench semantics)."""

    link: str = robot_param('ee_link', 'link to push', kind=str, per_joint=False)
    force: list = param([0.0, 0.0, -30.0], 'force in the world frame', 'N', length=3)
    torque: list = param([0.0, 0.0, 0.0], 'torque in the world frame', 'N*m', length=3)
    duration: float = param(0.2, 'push duration; < 0 continuous, 0 nothing', 's')


@dataclass
class SimConfig:
    """The PyBullet world and the ``hmppi_sim`` node."""

    robot: str = param('fixed', 'robot description: a name in config/robots (fixed, mobile, '
                       'iiwa, ...) or a path to a description YAML')
    physics_rate: float = param(1000.0, 'physics step rate', 'Hz', lo=100.0, hi=10000.0)
    gravity: float = param(9.81, 'gravity magnitude (the report used 0 for fixed base)', 'm/s^2',
                           lo=0.0, hi=30.0)
    joint_damping: float = param(0.0, 'PyBullet joint damping of the arm joints', lo=0.0)
    link_damping: float = param(0.0, 'PyBullet linear/angular link damping', lo=0.0, hi=1.0)
    initial_q: list = robot_param('ready_q', 'initial arm joint positions', 'rad')
    initial_base: list = param([0.0, 0.0, 0.0], 'initial base pose x, y, yaw', 'm, m, rad',
                               length=3)
    world_file: str = param('', 'world file (DESIGN §7): a name in worlds/ or a path; its '
                            'obstacles become static bodies, and contacts with them are counted')
    arm_mount: list = robot_param('arm_mount', 'arm base (the description\'s base_link) in the '
                                  'mobile base frame; must match the planner and controller '
                                  'arm_mount', 'm', per_joint=False, length=3)
    gui: bool = param(False, 'open the PyBullet GUI (needs a display)')
    real_time: bool = param(True, 'pace stepping to the wall clock (node only)')
    real_time_pace: float = param(1.0, 'with real_time: sim seconds per wall second (below 1 '
                                  'gives the planner and controller more wall time per sim '
                                  'second on a loaded machine; node only)', lo=0.05, hi=1.0)
    sched_fifo: bool = param(True, 'try SCHED_FIFO real-time priority for the sim process')
    ee_pose_rate: float = param(100.0, 'ee_pose and odom publish rate', 'Hz', lo=1.0, hi=1000.0)
    clock_rate: float = param(100.0, '/clock publish rate: every round(physics_rate / '
                              'clock_rate) physics steps (at most every step; joint_states '
                              'stays at physics_rate)', 'Hz', lo=1.0, hi=10000.0)
    command_timeout: float = param(0.05, 'hold the arm when no valid torque for this long (at '
                                   'least 1.5 times the measured command interval: a 10 Hz '
                                   'single-level planner gets 0.15 s)', 's', lo=0.001, hi=10.0)
    track_reference: bool = param(False, 'single_level_1khz: track reference_trajectory with '
                                  'eq. 1 + gravity at every physics step (no torque commands)')
    track_bandwidth: float = param(20.0, 'single_level_1khz: acceleration-space PD bandwidth '
                                   'of the tracking (match hmppi_planner pd_bandwidth)', 'rad/s',
                                   lo=0.0, hi=1000.0)
    hold_damping: float = param(2.0, 'joint damping used while holding', 'N*m*s/rad', lo=0.0)
    max_push_force: float = param(200.0, 'largest accepted push force', 'N', lo=0.0)
    max_push_duration: float = param(5.0, 'longest accepted push', 's', lo=0.0)
    tool_contact_stiffness: float = param(3.0e4, 'contact stiffness of the tool links (the '
                                          'ft_link and below) when a task table is present',
                                          'N/m', lo=1.0)
    tool_contact_damping: float = param(1.0e3, 'contact damping of the tool links', 'N*s/m',
                                        lo=0.0)
    table_friction: float = param(0.3, 'lateral friction of a task table top', lo=0.0, hi=5.0)
    ft_sensor_every: int = param(2, 'publish ft_sensor every N physics steps while a table '
                                 'is present (2: 500 Hz, half the 1 kHz callbacks the '
                                 'controller serves; 1: every step)', lo=1, hi=2)
    push: PushConfig = section(PushConfig)

    def __post_init__(self):
        """Fill the fields left empty from the robot description (:func:`complete`)."""
        complete(self, type(self).__name__)


@dataclass
class PlannerConfig:
    """STORM-MPPI planner (eq. 18-27) and the ``hmppi_planner`` node."""

    robot: str = param('fixed', 'robot description: a name in config/robots (fixed, mobile, '
                       'iiwa, ...) or a path to a description YAML')
    mode: str = param('hierarchical', 'hierarchical: publish a reference; single_level: publish '
                      'torques itself (the report STORM baseline); single_level_1khz: publish a '
                      'reference the sim tracks at 1 kHz (hmppi_sim track_reference)',
                      choices=('hierarchical', 'single_level', 'single_level_1khz'))
    rate: float = param(10.0, 'planning rate', 'Hz', lo=0.1, hi=1000.0)
    num_samples: int = param(1000, 'K, rollouts per step', lo=4, hi=100000)
    horizon: int = param(20, 'H, steps per rollout', lo=2, hi=200)
    time_grid: str = param('nonuniform', "STORM's grid (dt for base_ratio of H, then up to "
                           'max_dt) or uniform dt', choices=('nonuniform', 'uniform'))
    dt: float = param(0.02, 'first (or every) step of the time grid', 's', lo=1e-4, hi=1.0)
    max_dt: float = param(0.1, 'last step of the non-uniform grid (STORM: 0.2; 0.1 reaches '
                          'goals faster here, 0.8 s look-ahead)', 's', lo=1e-4, hi=2.0)
    base_ratio: float = param(0.5, 'fraction of the horizon at dt', lo=0.0, hi=1.0)
    temperature: float = param(0.05, 'beta (= lambda of eq. 18), softmax temperature', lo=1e-9)
    ess_target: float = param(0.0, 'adapt beta each step towards this effective sample size '
                              '(0: fixed temperature; docs/motion.md)', lo=0.0)
    ess_gain: float = param(0.5, 'beta *= (ess_target / ess)^ess_gain per step', lo=0.0, hi=2.0)
    temperature_range: list = param([1e-3, 100.0], 'bounds of the adapted beta', length=2,
                                    lo=1e-9)
    discount: float = param(0.98, 'gamma of eq. 19/27', lo=0.0, hi=1.0)
    step_size_mean: float = param(0.9, 'alpha_mu of eq. 25', lo=0.0, hi=1.0)
    step_size_cov: float = param(0.3, 'alpha_sigma of eq. 26', lo=0.0, hi=1.0)
    update_cov: bool = param(False, 'blend the covariance (eq. 26); STORM keeps it fixed')
    noise_std: list = robot_param(0.6, 'initial std of the acceleration noise', 'rad/s^2',
                                  lo=0.0)
    min_std: float = param(0.05, 'floor of the adapted std', 'rad/s^2', lo=0.0)
    num_knots: int = param(5, 'spline knots per sampled sequence', lo=2, hi=50)
    num_zero_samples: int = param(10, 'zero-acceleration (coast) sequences always evaluated',
                                  lo=0, hi=1000)
    noise_scales: list = param([1.0, 0.3, 0.1], 'std multipliers of equal groups of the noise '
                               'library (ours: coarse search and fine refinement at once)',
                               lo=0.0)
    noise_banks: int = param(1, 'noise libraries drawn at start and cycled per call (1: '
                             "STORM's fixed library)", lo=1, hi=64)
    compile: bool = param(False, 'torch.compile the batched forward kinematics (first call '
                          'takes seconds)')
    split_noise: bool = param(True, 'mobile: a third of the samples perturb only the arm and '
                              'a third only the base (stops the base random walk)')
    base_park_radius: float = param(0.02, 'mobile: hand-to-goal distance below which the base '
                                    'parks and the arm alone holds the goal (ours); 0 never',
                                    'm', lo=0.0)
    base_release_radius: float = param(0.08, 'mobile: a parked base moves again beyond this '
                                       'hand-to-goal distance', 'm', lo=0.0)
    hold_position_weight: float = param(0.0, 'holding (issue 15, docs/holding.md): once the '
                                        'hand is within hold_radius of the goal, every rollout '
                                        'step also costs this weight times its hand-to-goal '
                                        'distance and the first coasting samples brake the '
                                        'joint velocity to rest, so the hand stays on the goal '
                                        'while the orientation converges; 0 off',
                                        '1/m', lo=0.0)
    hold_radius: float = param(0.01, 'holding starts when the hand is within this distance of '
                               'the goal (and within goal_orientation_tolerance)', 'm',
                               lo=0.0)
    hold_release_radius: float = param(0.03, 'holding ends beyond this hand-to-goal distance '
                                       '(hysteresis; a new goal ends it too)', 'm', lo=0.0)
    max_acceleration: float = param(5.0, 'action bound on |qdd|', 'rad/s^2', lo=0.01)
    base_noise_std: list = param([0.3, 0.3, 0.5], 'std of base velocity noise vx, vy, w',
                                 'm/s, m/s, rad/s', lo=0.0, length=3)
    base_max_velocity: list = robot_param(_base_velocity, 'base limits vx, vy, w',
                                          'm/s, m/s, rad/s', lo=0.0, per_joint=False, length=3)
    arm_mount: list = robot_param('arm_mount', 'arm base (the description\'s base_link) in the '
                                  'mobile base frame', 'm', per_joint=False, length=3)
    goal_position: list = param([0.5, 0.2, 0.4], 'default goal position (world)', 'm', length=3)
    goal_orientation: list = param([1.0, 0.0, 0.0, 0.0], 'default goal quaternion x y z w',
                                   length=4)
    goal_tolerance: float = param(0.01, 'position error counted as reached', 'm', lo=0.0)
    goal_orientation_tolerance: float = param(0.1, 'orientation error counted as reached',
                                              'rad', lo=0.0)
    costs: list = param(['pose', 'equilibrium', 'base_goal', 'joint_limits', 'stop', 'velocity',
                         'coordination'], 'cost terms to build, in order')
    pose: PoseCostConfig = section(PoseCostConfig)
    equilibrium: EquilibriumCostConfig = section(EquilibriumCostConfig)
    base_goal: BaseGoalCostConfig = section(BaseGoalCostConfig)
    joint_limits: JointLimitCostConfig = section(JointLimitCostConfig)
    stop: StopCostConfig = section(StopCostConfig)
    velocity: VelocityCostConfig = section(VelocityCostConfig)
    coordination: CoordinationConfig = section(CoordinationConfig)
    terminal_pose: TerminalPoseCostConfig = section(TerminalPoseCostConfig)
    straight_line: StraightLineCostConfig = section(StraightLineCostConfig)
    base_smoothness: BaseSmoothnessCostConfig = section(BaseSmoothnessCostConfig)
    obstacle: ObstacleCostConfig = section(ObstacleCostConfig)
    self_collision: SelfCollisionCostConfig = section(SelfCollisionCostConfig)
    trackability: TrackabilityCostConfig = section(TrackabilityCostConfig)
    world_file: str = param('', 'world file (DESIGN §7): a name in worlds/ or a path; the '
                            'obstacle term plans around its obstacles; empty: none')
    wipe_path: WipePathCostConfig = section(WipePathCostConfig)
    wipe: WipeConfig = section(WipeConfig)
    force: ForceControlConfig = section(ForceControlConfig)
    kp: list = robot_param('kp', 'single_level: PD stiffness of eq. 1', 'N*m/rad', lo=0.0)
    kd: list = robot_param('kd', 'single_level: PD damping of eq. 1', 'N*m*s/rad', lo=0.0)
    pd_space: str = param('acceleration', 'single_level: PD part of eq. 1 (see the '
                          'controller)', choices=PD_SPACES)
    pd_bandwidth: float = param(20.0, 'single_level: acceleration-space PD bandwidth',
                                'rad/s', lo=0.0, hi=1000.0)
    gain_margin: float = param(0.3, 'single_level: largest Kd*dt/M_ii or w*dt at its period',
                               lo=0.01, hi=1.0)
    gravity: float = param(9.81, 'single_level: gravity of the dynamics model (match the sim)',
                           'm/s^2', lo=0.0, hi=30.0)
    device: str = param('cpu', 'torch device', choices=DEVICES)
    dtype: str = param('float32', 'torch dtype', choices=DTYPES)
    seed: int = param(0, 'random seed', lo=0)
    torch_threads: int = param(1, 'torch intra-op threads', lo=1, hi=64)

    def __post_init__(self):
        """Fill the fields left empty from the robot description (:func:`complete`)."""
        complete(self, type(self).__name__)


#: Impedance presets of the controller (``ControllerConfig.impedance``): how hard eq. 1 holds
#: the hand on the reference. ``pd_bandwidth`` w (rad/s; w dt stays below ``gain_margin`` at the
#: control rate, so every preset is stable there), the MPPI action bound ``max_acceleration``
#: (rad/s^2: how hard the controller may pull back), ``desired_blend`` beta (how much of the
#: measured state eq. 1's desired state takes each step: a large beta lets a push move the
#: desired state along, i.e. gives way) and ``desired_max_error`` (rad, the cap on
#: ``|q_des - q|``). ``stiff`` keeps w = 20: w = 30 held pushes to 0.5 cm instead of ~0.9 cm
#: but, like w = 40 on the iiwa (config/iiwa.yaml), is stable only for shorter zero-order holds
#: than a starved controller leaves. Measured in lock-step: docs/impedance.md.
IMPEDANCE = {
    'stiff': {'pd_bandwidth': 20.0, 'max_acceleration': 30.0, 'desired_blend': 0.05,
              'desired_max_error': 0.15},
    'medium': {'pd_bandwidth': 20.0, 'max_acceleration': 10.0, 'desired_blend': 0.2,
               'desired_max_error': 0.05},
    'compliant': {'pd_bandwidth': 8.0, 'max_acceleration': 3.0, 'desired_blend': 0.6,
                  'desired_max_error': 0.02},
}


@dataclass
class ControllerConfig:
    """Energy-MPPI controller (eq. 28-31) and the ``hmppi_controller`` node."""

    robot: str = param('fixed', 'robot description: a name in config/robots (fixed, mobile, '
                       'iiwa, ...) or a path to a description YAML')
    rate: float = param(200.0, 'control rate', 'Hz', lo=1.0, hi=2000.0)
    num_samples: int = param(500, 'K, rollouts per step', lo=4, hi=100000)
    horizon: int = param(2, 'H, steps per rollout', lo=1, hi=50)
    dt: float = param(0.02, 'rollout step', 's', lo=1e-4, hi=1.0)
    temperature: float = param(0.2, 'lambda, softmax temperature', lo=1e-9)
    noise_std: list = robot_param(4.0, 'std of the acceleration noise', 'rad/s^2', lo=0.0)
    step_size_mean: float = param(0.8, 'alpha_mu, blend of the new mean', lo=0.0, hi=1.0)
    max_acceleration: float = param(10.0, 'action bound on |qdd|', 'rad/s^2', lo=0.01)
    base_noise_std: list = param([0.05, 0.05, 0.1], 'std of base velocity noise vx, vy, w '
                                 '(small: a jerky base shakes the arm, whose model has no base '
                                 'motion)', 'm/s, m/s, rad/s', lo=0.0, length=3)
    base_max_velocity: list = robot_param(_base_velocity, 'base limits vx, vy, w',
                                          'm/s, m/s, rad/s', lo=0.0, per_joint=False, length=3)
    base_max_acceleration: list = param([2.0, 2.0, 6.0], 'rate limit of the commanded base '
                                        'twist (ours: a twist that jumps every step re-steers '
                                        'the wheels and shakes the arm)',
                                        'm/s^2, m/s^2, rad/s^2', lo=0.0, length=3)
    arm_mount: list = robot_param('arm_mount', 'arm base (the description\'s base_link) in the '
                                  'mobile base frame', 'm', per_joint=False, length=3)
    costs: list = param(['energy', 'joint_limits', 'velocity'],
                        'cost terms to build, in order (task_pose needs the planner pose term)')
    energy: EnergyCostConfig = section(EnergyCostConfig)
    joint_limits: JointLimitCostConfig = section(JointLimitCostConfig)
    velocity: VelocityCostConfig = section(VelocityCostConfig)
    task_pose: TaskPoseCostConfig = section(TaskPoseCostConfig)
    obstacle: ControllerObstacleCostConfig = section(ControllerObstacleCostConfig)
    self_collision: SelfCollisionCostConfig = section(SelfCollisionCostConfig)
    world_file: str = param('', 'world file (DESIGN §7): a name in worlds/ or a path; the '
                            'obstacle term keeps clear of its obstacles; empty: none')
    wipe: WipeConfig = section(WipeConfig)
    force: ForceControlConfig = section(ForceControlConfig)
    kp: list = robot_param('kp', 'nominal PD stiffness of eq. 1 (scaled down for stability at '
                           'rate)', 'N*m/rad', lo=0.0)
    kd: list = robot_param('kd', 'nominal PD damping of eq. 1 (scaled down for stability at '
                           'rate)', 'N*m*s/rad', lo=0.0)
    pd_space: str = param('acceleration', 'PD part of eq. 1: acceleration (through M, '
                          'decoupled, stable in every posture) or torque (eq. 1 as printed)',
                          choices=PD_SPACES)
    pd_bandwidth: float = param(20.0, 'acceleration-space PD bandwidth w (Kp = w^2, Kd = 2 w)',
                                'rad/s', lo=0.0, hi=1000.0)
    gain_margin: float = param(0.3, 'largest Kd*dt/M_ii (torque) or w*dt (acceleration) '
                               'allowed at the command period', lo=0.01, hi=1.0)
    gravity: float = param(9.81, 'gravity of the dynamics model (match the sim)', 'm/s^2',
                           lo=0.0, hi=30.0)
    desired_blend: float = param(0.2, 'beta, share of the measured state blended into the '
                                 'integrated desired state of eq. 1 each step (1: the desired '
                                 'state is the measurement, so the PD part idles)', lo=0.0,
                                 hi=1.0)
    desired_max_error: float = param(0.05, 'cap on |q_des - q| so the PD part of eq. 1 stays '
                                     'bounded after a push', 'rad', lo=0.0)
    impedance: str = param('', 'impedance preset: stiff, medium or compliant (hand-guidable) '
                           'sets pd_bandwidth, max_acceleration, desired_blend and '
                           'desired_max_error together (IMPEDANCE); empty: those four as given',
                           choices=('',) + tuple(IMPEDANCE))
    reference_timeout: float = param(0.5, 'hold when the reference is older than this', 's',
                                     lo=0.01, hi=60.0)
    state_timeout: float = param(0.05, 'stop commanding when joint_states is older than this',
                                 's', lo=0.001, hi=10.0)
    device: str = param('cpu', 'torch device', choices=DEVICES)
    dtype: str = param('float32', 'torch dtype', choices=DTYPES)
    seed: int = param(0, 'random seed', lo=0)
    torch_threads: int = param(1, 'torch intra-op threads', lo=1, hi=64)

    def __post_init__(self):
        """Fill the fields left empty from the robot description; apply the impedance preset."""
        complete(self, type(self).__name__)
        apply_impedance(self, type(self).__name__)


def apply_impedance(cfg, source='<params>'):
    """Set the four settings of ``cfg.impedance``'s preset (:data:`IMPEDANCE`); no preset: none.

    A preset replaces its four settings; one of them also set to a value of its own (neither
    the field's default nor any preset's, which a config written out under another preset
    carries) is a contradiction and raises :class:`ConfigError` rather than being silently
    overridden.

    :param cfg: a :class:`ControllerConfig`
    :param source: origin named in error messages
    """
    if not cfg.impedance:
        return
    defaults = {f.name: f.default for f in fields(cfg)}
    for key, value in IMPEDANCE[cfg.impedance].items():
        mine = getattr(cfg, key)
        if mine != defaults[key] and all(mine != p[key] for p in IMPEDANCE.values()):
            raise ConfigError(f'{source}: impedance "{cfg.impedance}" sets {key} to {value}, but '
                              f'{key} is {mine}: leave impedance empty to choose {key} yourself')
        setattr(cfg, key, value)


NODE_CONFIGS = {
    'hmppi_sim': SimConfig,
    'hmppi_planner': PlannerConfig,
    'hmppi_controller': ControllerConfig,
}


# --------------------------------------------------------------------------------------------
# Generic machinery: flatten, describe, validate.

@dataclass
class ParamSpec:
    """One flattened (dotted) parameter of a config dataclass."""

    name: str
    kind: type
    default: typing.Any
    description: str
    unit: str
    lo: typing.Any
    hi: typing.Any
    choices: typing.Any
    length: typing.Any
    robot: typing.Any = None      # f(RobotDescription) -> default, for fields empty by default
    per_joint: bool = False       # one value per arm joint of the robot

    @property
    def from_robot(self):
        """True when an empty value means "from the robot description"."""
        return self.robot is not None

    def describe(self):
        """Return the description with unit and range, as shown to ROS users."""
        text = self.description
        extra = []
        if self.unit:
            extra.append(f'unit: {self.unit}')
        if self.lo is not None or self.hi is not None:
            extra.append(f'range: [{self.lo}, {self.hi}]')
        if self.choices:
            extra.append('one of: ' + ', '.join(map(str, self.choices)))
        return text + (' (' + '; '.join(extra) + ')' if extra else '')


def param_specs(cls, prefix=''):
    """List the flattened parameters of a config dataclass.

    :param cls: a config dataclass type
    :param prefix: dotted prefix for nested sections
    :returns: list of :class:`ParamSpec`
    """
    specs = []
    hints = typing.get_type_hints(cls)
    for f in fields(cls):
        name = prefix + f.name
        kind = hints[f.name]
        if f.metadata.get('section'):
            specs.extend(param_specs(kind, name + '.'))
            continue
        default = f.default if f.default is not MISSING else f.default_factory()
        m = f.metadata
        specs.append(ParamSpec(name, kind, default, m.get('description', ''), m.get('unit', ''),
                               m.get('lo'), m.get('hi'), m.get('choices'), m.get('length'),
                               m.get('robot'), bool(m.get('per_joint', False))))
    return specs


def flatten(d, prefix=''):
    """Flatten nested dicts into dotted keys (the ROS parameter naming).

    :param d: nested dict
    :param prefix: dotted prefix
    """
    out = {}
    for k, v in d.items():
        key = prefix + str(k)
        if isinstance(v, dict):
            out.update(flatten(v, key + '.'))
        else:
            out[key] = v
    return out


def check_value(spec, value, source='<params>'):
    """Validate and normalise one value against its spec; raise :class:`ConfigError` if bad.

    :param spec: the :class:`ParamSpec`
    :param value: the candidate value
    :param source: file or origin named in the error message
    :returns: the normalised value (ints become floats for float fields, tuples become lists)
    """
    def fail(why):
        raise ConfigError(f'{source}: parameter "{spec.name}": {why} (got {value!r})')

    def number(v, integer):
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            fail('expected an integer' if integer else 'expected a number')
        if integer and not isinstance(v, int):
            fail('expected an integer')
        if not math.isfinite(v):
            fail('must be finite')
        if spec.lo is not None and v < spec.lo:
            fail(f'must be >= {spec.lo}')
        if spec.hi is not None and v > spec.hi:
            fail(f'must be <= {spec.hi}')
        return int(v) if integer else float(v)

    kind = spec.kind
    if kind is bool:
        if not isinstance(value, bool):
            fail('expected true or false')
        return value
    if kind is int:
        return number(value, True)
    if kind is float:
        return number(value, False)
    if kind is str:
        if not isinstance(value, str):
            fail('expected a string')
        if spec.choices and value not in spec.choices:
            fail('must be one of ' + ', '.join(spec.choices))
        return value
    if kind is list:
        if not isinstance(value, (list, tuple)):
            fail('expected a list')
        value = list(value)
        if spec.length is not None and len(value) != spec.length and not (
                spec.from_robot and not value):
            fail(f'expected {spec.length} values' + (' (or none: from the robot)'
                                                     if spec.from_robot else ''))
        if spec.default and isinstance(spec.default[0], str):
            if not all(isinstance(v, str) for v in value):
                fail('expected a list of strings')
            return value
        return [number(v, False) for v in value]
    fail(f'unsupported type {kind}')  # pragma: no cover


def from_params(cls, params, source='<params>'):
    """Build a config dataclass from a (nested or dotted) parameter dict, validating every key.

    :param cls: the config dataclass type
    :param params: dict of parameter values; missing keys keep their defaults
    :param source: file name used in error messages
    :returns: an instance of ``cls``
    :raises ConfigError: unknown key, wrong type or out-of-range value
    """
    flat = flatten(params or {})
    specs = {s.name: s for s in param_specs(cls)}
    for key in flat:
        if key not in specs:
            raise ConfigError(f'{source}: unknown parameter "{key}" for {cls.__name__}')
    obj = cls()
    for key, value in flat.items():
        set_param(obj, key, check_value(specs[key], value, source))
    validate(obj, source)
    return obj


def set_param(obj, dotted, value):
    """Set a dotted field on a config object (no validation).

    :param obj: config dataclass instance
    :param dotted: dotted name such as ``pose.weight``
    :param value: new value
    """
    *path, last = dotted.split('.')
    for p in path:
        obj = getattr(obj, p)
    setattr(obj, last, value)


def get_param(obj, dotted):
    """Read a dotted field of a config object.

    :param obj: config dataclass instance
    :param dotted: dotted name such as ``pose.weight``
    """
    for p in dotted.split('.'):
        obj = getattr(obj, p)
    return obj


def to_params(obj):
    """Flatten a config object into ``{dotted name: value}``.

    :param obj: config dataclass instance
    """
    return {s.name: get_param(obj, s.name) for s in param_specs(type(obj))}


def validate(obj, source='<params>'):
    """Cross-field checks that single-field ranges cannot express.

    :param obj: config dataclass instance
    :param source: origin named in error messages
    :raises ConfigError: on an inconsistent combination, an unknown robot or a per-joint list
        whose length is not the robot's joint count
    """
    complete(obj, source)
    if isinstance(obj, ControllerConfig):
        apply_impedance(obj, source)
    costs = getattr(obj, 'costs', None)
    if costs is not None:
        for name in costs:
            section_obj = getattr(obj, name, None)
            if not is_dataclass(section_obj) or not hasattr(section_obj, 'weight'):
                raise ConfigError(f'{source}: parameter "costs": unknown cost term "{name}" for '
                                  f'{type(obj).__name__}')
    if isinstance(obj, PlannerConfig):
        q = obj.goal_orientation
        if math.sqrt(sum(x * x for x in q)) < 1e-6:
            raise ConfigError(f'{source}: parameter "goal_orientation": zero quaternion')
        if obj.time_grid == 'nonuniform' and obj.max_dt < obj.dt:
            raise ConfigError(f'{source}: parameter "max_dt": must be >= dt for a non-uniform '
                              'grid')


def robot_of(obj, source='<params>'):
    """The robot description a config names (``obj.robot``).

    :param obj: a config with a ``robot`` field
    :param source: origin named in error messages
    :returns: :class:`~hmppi_ros.core.description.RobotDescription`
    :raises ConfigError: naming the key, for an unknown robot or a bad description
    """
    try:
        return load_robot(obj.robot)
    except ConfigError as exc:
        raise ConfigError(f'{source}: parameter "robot": {exc}') from None


def complete(obj, source='<params>'):
    """Fill the fields that are empty by default from the config's robot; check the lengths.

    Every field declared with :func:`robot_param` that is empty (``[]``, ``''``) takes the
    robot's value (``initial_q`` the ready pose, ``kp``/``kd`` the nominal gains, ...). A value
    this function filled for one robot is refilled when ``robot`` has changed since (a config
    built with the default robot and then pointed at another one). Idempotent.

    :param obj: config dataclass instance with a ``robot`` field (others are left alone)
    :param source: origin named in error messages
    :returns: the :class:`~hmppi_ros.core.description.RobotDescription`, or None
    :raises ConfigError: unknown robot, or a per-joint list of the wrong length
    """
    if not hasattr(obj, 'robot'):
        return None
    robot = robot_of(obj, source)
    filled = obj.__dict__.setdefault('_filled_from_robot', {})
    for spec in param_specs(type(obj)):
        if not spec.from_robot:
            continue
        value = get_param(obj, spec.name)
        stale = spec.name in filled and filled[spec.name][0] != robot.source and (
            value == filled[spec.name][1])
        if (isinstance(value, (list, tuple, str)) and len(value) == 0) or stale:
            value = spec.robot(robot)
            value = list(value) if isinstance(value, (list, tuple)) else value
            set_param(obj, spec.name, value)
            filled[spec.name] = (robot.source, list(value) if isinstance(value, list)
                                 else value)
        elif spec.per_joint and len(value) != robot.n_joints:
            raise ConfigError(f'{source}: parameter "{spec.name}": expected {robot.n_joints} '
                              f'values, one per joint of robot "{obj.robot}" '
                              f'({", ".join(robot.joints)}), or none for the default '
                              f'(got {value!r})')
    return robot


def read_yaml(path):
    """Read a ROS parameter YAML file into ``{node_name: params}``.

    :param path: file path
    :raises ConfigError: if the file is not in the ``node: ros__parameters:`` form
    """
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise ConfigError(f'{path}: invalid YAML: {exc}') from exc
    if not isinstance(data, dict):
        raise ConfigError(f'{path}: expected a mapping of node names')
    out = {}
    for node, body in data.items():
        if not isinstance(body, dict) or set(body) != {'ros__parameters'}:
            raise ConfigError(f'{path}: node "{node}" must hold exactly "ros__parameters:"')
        out[node.lstrip('/')] = body['ros__parameters'] or {}
    return out


def load_config(path, node_name):
    """Load and validate one node's section of a ROS parameter file.

    :param path: YAML file in the ``node_name: ros__parameters:`` form
    :param node_name: ``hmppi_sim``, ``hmppi_planner`` or ``hmppi_controller``
    :returns: the node's config dataclass instance
    """
    if node_name not in NODE_CONFIGS:
        raise ConfigError(f'{path}: unknown node "{node_name}"')
    sections = read_yaml(path)
    unknown = set(sections) - set(NODE_CONFIGS) - {'use_sim_time'}
    if unknown:
        raise ConfigError(f'{path}: unknown node section(s): {", ".join(sorted(unknown))}')
    params = dict(sections.get(node_name, {}))
    params.pop('use_sim_time', None)
    return from_params(NODE_CONFIGS[node_name], params, str(path))


def load_all(path):
    """Load the sim, planner and controller configs from one file.

    :param path: YAML file
    :returns: ``(SimConfig, PlannerConfig, ControllerConfig)``
    """
    return tuple(load_config(path, n) for n in ('hmppi_sim', 'hmppi_planner', 'hmppi_controller'))


def config_path(name):
    """Resolve a robot's node config name or a file path to a config file path.

    ``fixed`` and ``mobile`` are ``config/fixed_base.yaml`` and ``config/mobile_base.yaml``;
    any other bare name ``N`` is ``config/N.yaml`` when that file exists or ``N`` names a robot
    description (``iiwa``); anything else is taken as a path.

    :param name: ``fixed``, ``mobile``, ``iiwa``, ... or a path to a YAML file
    """
    name = str(name)
    if name in _CONFIG_FILES:
        return config_dir() / _CONFIG_FILES[name]
    if '/' not in name and not name.endswith(('.yaml', '.yml')):
        shipped = config_dir() / f'{name}.yaml'
        if shipped.is_file() or name in robot_names():
            return shipped
    return Path(name)
