"""ament_python package: `colcon build` on a ROS 2 Jazzy install, or `pip install .` anywhere."""

from glob import glob

from setuptools import find_packages, setup

package_name = "tdavq_ros"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(include=["tdavq_ros", "tdavq_ros.*", "sim_bridge", "sim_bridge.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{package_name}"]),
        (f"share/{package_name}", ["package.xml"]),
        (f"share/{package_name}/launch", glob("launch/*.launch.py")),
        (f"share/{package_name}/config", glob("config/*.yaml")),
        (f"share/{package_name}/config/maps", glob("config/maps/*")),
    ],
    python_requires=">=3.10",
    # On a ROS install these come from rosdep (package.xml); with pip, from PyPI.
    install_requires=[
        "numpy>=1.26",
        "pyyaml",
        "matplotlib",
        "gymnasium",
        "pybullet",
        "rosbags",
        "tqdm",
        "pillow",
    ],
    extras_require={
        "ros": [
            "ros-jazzy-rclpy[fastrtps]",
            "ros-jazzy-std-msgs",
            "ros-jazzy-std-srvs",
            "ros-jazzy-geometry-msgs",
            "ros-jazzy-sensor-msgs",
            "ros-jazzy-visualization-msgs",
            "ros-jazzy-diagnostic-msgs",
            "ros-jazzy-rosgraph-msgs",
            "ros-jazzy-nav-msgs",
            "ros-jazzy-lifecycle-msgs",
        ],
        # the compiled headless fast path (tdavq_ros.fast); the nodes never need it
        "fast": ["numba>=0.60"],
        # the ray backend of tdavq experiment / reproduce / sweep (--backend ray)
        "cluster": ["ray>=2.61"],
        # the DQN peer (tdavq experiment peers); torch 2.13.0 is the CPU build on this machine
        "baselines": ["torch==2.13.0", "stable-baselines3"],
        "test": [
            "pytest",
            "hypothesis",
            "ruff",
            "colcon-core",
            "colcon-ros",
            "colcon-python-setup-py",
            "mcap",
            "mcap-ros2-support",
        ],
    },
    zip_safe=True,
    maintainer="tdavq_ros developers",
    maintainer_email="dev@tdavq.local",
    description="TD-AVQ adaptive state-space partitioning for robot motion policies on ROS 2",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "planner = tdavq_ros.nodes.planner:main",
            "sim = sim_bridge.sim_node:main",
            "recorder = tdavq_ros.nodes.recorder:main",
            "tdavq = tdavq_ros.cli:main",
        ],
    },
)
