"""ROS-free core of neurodyn_nav: numpy only, never rclpy or message packages."""
