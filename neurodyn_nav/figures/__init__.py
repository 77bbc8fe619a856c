"""Figures of the documentation and the studies behind them (matplotlib; no ROS)."""
