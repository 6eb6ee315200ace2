"""sim + planner for one task: ``ros2 launch tdavq_ros tdavq.launch.py task:=critical_maze``.

Arguments: ``task`` (a file name in share/tdavq_ros/config without .yaml), ``params_file`` (a
task file of your own instead), ``mode`` (realtime | lockstep: the sim publishes /clock and the
planner uses sim time), ``rate`` (control rate, Hz, used by both nodes).
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import (
    LaunchConfiguration,
    PathJoinSubstitution,
    PythonExpression,
)
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare


def generate_launch_description():
    task = LaunchConfiguration("task")
    params_file = LaunchConfiguration("params_file")
    mode = LaunchConfiguration("mode")
    rate = LaunchConfiguration("rate")
    lockstep = PythonExpression(["'", mode, "' == 'lockstep'"])
    default_file = PathJoinSubstitution(
        [FindPackageShare("tdavq_ros"), "config", PythonExpression(["'", task, "' + '.yaml'"])]
    )
    return LaunchDescription(
        [
            DeclareLaunchArgument(
                "task",
                default_value="open_maze",
                description="open_maze, critical_maze or peg_in_hole",
            ),
            DeclareLaunchArgument(
                "params_file",
                default_value=default_file,
                description="task parameter file (both nodes' sections)",
            ),
            DeclareLaunchArgument(
                "mode",
                default_value="realtime",
                choices=["realtime", "lockstep"],
                description="realtime, or lockstep with /clock from the sim",
            ),
            DeclareLaunchArgument("rate", default_value="10.0", description="control rate (Hz)"),
            Node(
                package="tdavq_ros",
                executable="sim",
                name="tdavq_sim",
                output="screen",
                parameters=[params_file, {"task_file": params_file, "mode": mode, "rate": rate}],
            ),
            Node(
                package="tdavq_ros",
                executable="planner",
                name="tdavq_planner",
                output="screen",
                parameters=[
                    params_file,
                    {"task_file": params_file, "use_sim_time": lockstep, "control_rate": rate},
                ],
            ),
        ]
    )
