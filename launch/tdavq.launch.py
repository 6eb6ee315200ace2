"""sim + planner for one task: ``ros2 launch tdavq_ros tdavq.launch.py task:=critical_maze``.

Arguments: ``task`` (a file name in share/tdavq_ros/config without .yaml), ``params_file`` (a
task file of your own instead), ``mode`` (realtime | lockstep: the sim publishes /clock and
waits for each answer, the planner in lock-step | freerun: the sim publishes /clock and never
waits, the planner on sim time), ``use_sim_time`` (default: true unless mode is realtime; true
with ``sim:=false`` for Gazebo), ``rate`` (control rate, Hz, used by both nodes), ``autostart``
(false: the planner waits, unconfigured, for a lifecycle manager), ``sim`` (false: no simulator,
for a real robot's driver), ``pose_topic`` / ``wrench_topic`` / ``cmd_vel_topic`` /
``scan_topic`` / ``map_pose_topic`` (the driver's topic names the planner's ``pose`` /
``wrench`` / ``cmd_vel`` / ``range`` / ``map_pose`` are remapped to), ``pose_type`` (pose |
odometry | pose_with_covariance), ``drive`` (holonomic | differential: linear.x and angular.z
only).

A TurtleBot3 (Gazebo or the robot): ``ros2 launch tdavq_ros tdavq.launch.py task:=open_maze
sim:=false drive:=differential pose_type:=odometry pose_topic:=/odom cmd_vel_topic:=/cmd_vel
scan_topic:=/scan`` with ``frame_id: odom`` and ``stop_distance`` in your task file
(docs/robot.md). With AMCL add ``map_pose_topic:=/amcl_pose`` and ``map_pose: true``,
``frame_id: map`` in the task file; on a map of your own, ``params_file:=my_office.yaml`` (a
task file like config/office.yaml: both nodes read its map, relative to the file).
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
    sim_clock = PythonExpression(["'", mode, "' != 'realtime'"])
    default_file = PathJoinSubstitution(
        [FindPackageShare("tdavq_ros"), "config", PythonExpression(["'", task, "' + '.yaml'"])]
    )
    topics = [
        ("pose", LaunchConfiguration("pose_topic")),
        ("wrench", LaunchConfiguration("wrench_topic")),
        ("cmd_vel", LaunchConfiguration("cmd_vel_topic")),
        ("range", LaunchConfiguration("scan_topic")),
        ("map_pose", LaunchConfiguration("map_pose_topic")),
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
                choices=["realtime", "lockstep", "freerun"],
                description="realtime; lockstep with /clock from the sim, which waits for each "
                "answer; or freerun: /clock from the sim, which never waits",
            ),
            DeclareLaunchArgument(
                "use_sim_time",
                default_value=sim_clock,
                description="the planner on /clock (default: unless mode is realtime; true "
                "with sim:=false beside Gazebo)",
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
                choices=["pose", "odometry", "pose_with_covariance"],
                description="PoseStamped, nav_msgs/Odometry, or PoseWithCovarianceStamped "
                "(AMCL's amcl_pose) on the pose topic",
            ),
            DeclareLaunchArgument(
                "scan_topic", default_value="range", description="the driver's LaserScan"
            ),
            DeclareLaunchArgument(
                "map_pose_topic",
                default_value="map_pose",
                description="the localiser's pose (AMCL's /amcl_pose), read with map_pose: true",
            ),
            DeclareLaunchArgument(
                "drive",
                default_value="holonomic",
                choices=["holonomic", "differential"],
                description="holonomic, or differential: linear.x and angular.z only",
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
                        "use_sim_time": LaunchConfiguration("use_sim_time"),
                        "lockstep": lockstep,
                        "drive": LaunchConfiguration("drive"),
                        "control_rate": rate,
                        "autostart": LaunchConfiguration("autostart"),
                        "pose_type": LaunchConfiguration("pose_type"),
                    },
                ],
                remappings=topics,
            ),
        ]
    )
