"""Pure numeric core of geosync_estimator (no rclpy, no message packages)."""
