"""ROS 2 glue: the three nodes, their base class, parameters, messages and validation.

Thin rclpy layers over the ROS-free :mod:`hmppi_ros.core` and :mod:`hmppi_ros.sim`.
"""
