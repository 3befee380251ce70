"""Launch the hmppi_ros stack with ``ros2 launch hmppi_ros hmppi.launch.py`` (full ROS installs).

PyPI has no ``launch`` (DESIGN §6): without a full ROS install use ``scripts/run.sh``, which
starts the same three executables. Arguments:

- ``robot``: ``fixed`` (default), ``mobile``, ``iiwa`` or any robot with a ``config/ROBOT.yaml``
  (``fixed`` and ``mobile`` read ``config/fixed_base.yaml`` / ``config/mobile_base.yaml``);
- ``params``: a params file instead of the robot's;
- ``world``: a world file (DESIGN §7; a shipped name such as ``wall``, or a path) for all
  three nodes' ``world_file``, as ``scripts/run.sh --world``; empty (default): the params
  file's;
- ``view``: ``true`` also starts ``hmppi view`` (the browser view, ``view_port``, 8080);
- ``tf``: ``true`` (default) starts ``robot_state_publisher`` with the simulator's URDF, which
  turns ``joint_states`` into ``/tf`` (the nodes publish no ``/tf``: ``tf2_msgs`` is not on
  PyPI; see docs/view.md).

RViz: Fixed Frame ``world`` (the fixed-base arm's ``panda_link0`` sits at its origin); add
RobotModel (Description Topic ``/robot_description``), Path
(``/hmppi_planner/optimal_trajectory``), MarkerArray (``/hmppi_planner/rollouts``,
``/hmppi_sim/pushes``) and Wrench (``/ft_sensor``). On the mobile base ``/tf`` has no
``world`` -> ``base_link`` transform (``odom`` carries it).
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, ExecuteProcess, OpaqueFunction
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

EXECUTABLES = ('hmppi_sim', 'hmppi_planner', 'hmppi_controller')
CONFIGS = {'fixed': 'fixed_base.yaml', 'mobile': 'mobile_base.yaml'}


def params_file(context):
    """Return the params file for the ``robot`` / ``params`` arguments."""
    given = LaunchConfiguration('params').perform(context)
    if given:
        return given
    robot = LaunchConfiguration('robot').perform(context)
    share = get_package_share_directory('hmppi_ros')
    return os.path.join(share, 'config', CONFIGS.get(robot, f'{robot}.yaml'))


def nodes(context):
    """One Node per executable, all with the same params file (and ``world``, if given)."""
    params = [params_file(context)]
    world = LaunchConfiguration('world').perform(context)
    if world:
        params.append({'world_file': world})
    return [Node(package='hmppi_ros', executable=exe, name=exe, output='screen',
                 parameters=params) for exe in EXECUTABLES]


def state_publisher(context):
    """robot_state_publisher with the URDF the simulator loads (``/tf`` from joint_states)."""
    from hmppi_ros.ros.viz import file_uris
    from hmppi_ros.sim.assets import robot_urdf_text
    urdf = file_uris(robot_urdf_text(LaunchConfiguration('robot').perform(context)))
    # Its own copy of the description goes to another topic: the sim's is the one to read.
    return [Node(package='robot_state_publisher', executable='robot_state_publisher',
                 parameters=[{'robot_description': urdf}], output='screen',
                 remappings=[('robot_description', 'robot_state_publisher/robot_description')],
                 condition=IfCondition(LaunchConfiguration('tf')))]


def generate_launch_description():
    """Declare the arguments, the three nodes and the optional browser view."""
    return LaunchDescription([
        DeclareLaunchArgument('robot', default_value='fixed',
                              description='fixed, mobile, iiwa or a config/ROBOT.yaml name'),
        DeclareLaunchArgument('params', default_value='',
                              description='params file (default: the robot\'s)'),
        DeclareLaunchArgument('world', default_value='',
                              description='world file (a name in worlds/ or a path) for '
                              'every node\'s world_file; empty: the params file\'s'),
        DeclareLaunchArgument('view', default_value='false',
                              description='also start hmppi view (browser 3-D view)'),
        DeclareLaunchArgument('view_port', default_value='8080',
                              description='port of hmppi view'),
        DeclareLaunchArgument('tf', default_value='true',
                              description='start robot_state_publisher (/tf)'),
        OpaqueFunction(function=nodes),
        OpaqueFunction(function=state_publisher),
        ExecuteProcess(cmd=['hmppi', 'view', '--view-port', LaunchConfiguration('view_port')],
                       output='screen', condition=IfCondition(LaunchConfiguration('view'))),
    ])
