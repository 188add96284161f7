"""ROS 2 nodes of the audio part: capture, call detection and localisation, simulated array audio."""
