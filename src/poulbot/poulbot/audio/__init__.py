"""Chick calls from a microphone array around the arena: framing and checks of multichannel audio, FLAC
recording, simulated calls, band-limited call detection, SRP-PHAT localisation on the arena floor, fusion with
the vision tracks, and the robot's reaction to a distress call. Plain numpy/scipy, no ROS."""
