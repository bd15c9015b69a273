"""ROS 2 nodes (rclpy adapters over the ROS-free core)."""

from hydro_press_control.nodes import shutdown as _shutdown

# A node executable imports this package first: from here on a signal ends it quietly (numba's
# and rclpy's imports take seconds on a loaded machine).
_shutdown.stop_quietly_while_starting()
