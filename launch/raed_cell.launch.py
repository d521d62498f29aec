"""
Launch the raed_ros node graph: ``ros2 launch raed_ros raed_cell.launch.py``.

The same graph as ``raed cell`` for installations that have launch_ros:
simulator_node, distraction_node and aurora_node share one params file; the
launch shuts down when aurora_node exits (its run is done or it was stopped).
Arguments: ``config`` (params file, default the package's default.yaml),
``out`` (run directory), ``resume`` (true / false), ``namespace``.
The launch modules are imported inside the function, so this file can be
imported (and linted) where launch_ros is not installed.
"""

import os


def generate_launch_description():
    """Return the three nodes, their shared parameters and the shutdown rule."""
    from ament_index_python.packages import get_package_share_directory
    from launch import LaunchDescription
    from launch.actions import DeclareLaunchArgument, EmitEvent, RegisterEventHandler
    from launch.event_handlers import OnProcessExit
    from launch.events import Shutdown
    from launch.substitutions import LaunchConfiguration
    from launch_ros.actions import Node
    from launch_ros.parameter_descriptions import ParameterValue

    share = get_package_share_directory('raed_ros')
    config = LaunchConfiguration('config')
    namespace = LaunchConfiguration('namespace')
    arguments = [
        DeclareLaunchArgument('config', default_value=os.path.join(share, 'config',
                                                                   'default.yaml')),
        DeclareLaunchArgument('out', default_value='runs/cell'),
        DeclareLaunchArgument('resume', default_value='false'),
        DeclareLaunchArgument('namespace', default_value=''),
    ]
    simulator = Node(package='raed_ros', executable='simulator_node', namespace=namespace,
                     parameters=[config], output='screen')
    distraction = Node(package='raed_ros', executable='distraction_node',
                       namespace=namespace, parameters=[config], output='screen')
    aurora = Node(package='raed_ros', executable='aurora_node', namespace=namespace,
                  parameters=[config, {'out_dir': LaunchConfiguration('out'),
                                       'resume': ParameterValue(LaunchConfiguration('resume'),
                                                                value_type=bool),
                                       'expected_command_subscribers': 2}],
                  output='screen')
    shutdown = RegisterEventHandler(OnProcessExit(target_action=aurora,
                                                  on_exit=[EmitEvent(event=Shutdown())]))
    return LaunchDescription(arguments + [simulator, distraction, aurora, shutdown])
