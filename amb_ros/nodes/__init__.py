"""The ROS 2 nodes: thin adapters over ``amb_ros.core`` (one module per executable)."""
