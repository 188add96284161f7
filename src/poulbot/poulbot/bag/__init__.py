"""Recording and replay of ROS 2 bags without rosbag2: the type store, the recorder's core (QoS rule, topic
selection, split writer with a crash-safe flush policy), the player's schedule and `bag info`'s report. Plain
Python on rosbags; the rclpy side (record, play) lives in poulbot.tooling.bag_recorder and bag_player."""
