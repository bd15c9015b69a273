"""ROS 2 nodes (rclpy adapters over the ROS-free core)."""
