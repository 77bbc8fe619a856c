"""Record, replay and report rosbag2 bags with the rosbags library."""
