"""Pure numeric core of geosync_sim_sensor (no rclpy, no message packages)."""
