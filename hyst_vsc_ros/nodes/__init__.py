"""rclpy nodes: thin wrappers around :mod:`hyst_vsc_ros.core`."""
