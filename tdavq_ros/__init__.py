"""tdavq_ros: TD learning with adaptive vector quantization (TD-AVQ) for ROS 2."""

__version__ = "0.1.0"
