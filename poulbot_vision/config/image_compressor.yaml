# Parameters of poulbot_vision's image_compressor node (ROS params-file format): publishes <topic>/compressed
# beside the raw camera images, for a viewer or recorder on another computer (README: the graph on several
# computers).
/**:  # any node name and namespace: this file is for image_compressor nodes
  ros__parameters:
    topic: camera/image_raw
    format: jpeg                 # jpeg (lossy, small) | png (lossless)
    jpeg_quality: 90             # 1..100
    png_level: 1                 # 0..9
