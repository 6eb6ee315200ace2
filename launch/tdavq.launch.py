"""sim + planner for one task: ``ros2 launch tdavq_ros tdavq.launch.py task:=critical_maze``.

Arguments: ``task`` (a file name in share/tdavq_ros/config without .yaml), ``params_file`` (a
task file of your own instead), ``mode`` (realtime | lockstep: the sim publishes /clock and the
planner uses sim time), ``rate`` (control rate, Hz, used by both nodes), ``autostart`` (false:
the planner waits, unconfigured, for a lifecycle manager), ``sim`` (false: no simulator, for a
real robot's driver), ``pose_topic`` / ``wrench_topic`` / ``cmd_vel_topic`` (the driver's topic
names the planner's ``pose`` / ``wrench`` / ``cmd_vel`` are remapped to), ``pose_type`` (pose |
odometry: nav_msgs/Odometry on the pose topic).
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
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
    topics = [
        ("pose", LaunchConfiguration("pose_topic")),
        ("wrench", LaunchConfiguration("wrench_topic")),
        ("cmd_vel", LaunchConfiguration("cmd_vel_topic")),
    ]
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
            DeclareLaunchArgument(
                "autostart",
                default_value="true",
                choices=["true", "false"],
                description="configure and activate the planner at start (false: a lifecycle "
                "manager does it)",
            ),
            DeclareLaunchArgument(
                "sim",
                default_value="true",
                choices=["true", "false"],
                description="start the PyBullet simulator (false: a real robot driver)",
            ),
            DeclareLaunchArgument(
                "pose_topic", default_value="pose", description="the driver's pose topic"
            ),
            DeclareLaunchArgument(
                "wrench_topic", default_value="wrench", description="the driver's wrench topic"
            ),
            DeclareLaunchArgument(
                "cmd_vel_topic", default_value="cmd_vel", description="the driver's velocity input"
            ),
            DeclareLaunchArgument(
                "pose_type",
                default_value="pose",
                choices=["pose", "odometry"],
                description="PoseStamped, or nav_msgs/Odometry on the pose topic",
            ),
            Node(
                package="tdavq_ros",
                executable="sim",
                name="tdavq_sim",
                output="screen",
                parameters=[params_file, {"task_file": params_file, "mode": mode, "rate": rate}],
                remappings=topics,
                condition=IfCondition(LaunchConfiguration("sim")),
            ),
            Node(
                package="tdavq_ros",
                executable="planner",
                name="tdavq_planner",
                output="screen",
                parameters=[
                    params_file,
                    {
                        "task_file": params_file,
                        "use_sim_time": lockstep,
                        "control_rate": rate,
                        "autostart": LaunchConfiguration("autostart"),
                        "pose_type": LaunchConfiguration("pose_type"),
                    },
                ],
                remappings=topics,
            ),
        ]
    )
