"""Remote monitoring without ROS: the SwisTrack-compatible NMEA stream (sentences, parser, server core)."""
