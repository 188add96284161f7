"""Behaviour-based control of the PoulBot, without ROS: what the robot sees and does (types), its primitives
(primitives, random_walk), experiments declared in YAML (experiment, conditions) and their runner (runner) under
the safety layer and speed caps (safety, proximity), and how well it leads a group (leadership)."""
