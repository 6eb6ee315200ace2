"""The peg_in_hole task: `ros2 launch tdavq_ros peg_in_hole.launch.py [mode:=lockstep]`."""

from launch import LaunchDescription
from launch.actions import IncludeLaunchDescription
from launch.launch_description_sources import PythonLaunchDescriptionSource
from launch.substitutions import PathJoinSubstitution
from launch_ros.substitutions import FindPackageShare


def generate_launch_description():
    common = PathJoinSubstitution([FindPackageShare("tdavq_ros"), "launch", "tdavq.launch.py"])
    return LaunchDescription(
        [
            IncludeLaunchDescription(
                PythonLaunchDescriptionSource(common),
                launch_arguments={"task": "peg_in_hole"}.items(),
            )
        ]
    )
