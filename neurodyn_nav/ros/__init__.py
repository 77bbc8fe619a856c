"""Thin rclpy wrappers around the core: messages to arrays, parameters, QoS."""
