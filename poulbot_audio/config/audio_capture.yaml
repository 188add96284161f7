# Parameters of poulbot_audio's audio_capture node (ROS params-file format).
/**:
  ros__parameters:
    input_file: ""
    device: ""
    sample_rate_hz: 48000
    channel_count: 8
    block_size: 2400
    # 8 microphones along the walls, 2 cm in, 30 cm up: corners and mid-walls, from corner A anticlockwise
    microphone_positions: [0.02, 0.02, 0.3, 1.5, 0.02, 0.3, 2.98, 0.02, 0.3, 2.98, 1.5, 0.3,
                           2.98, 2.98, 0.3, 1.5, 2.98, 0.3, 0.02, 2.98, 0.3, 0.02, 1.5, 0.3]
    record_path: "audio.flac"
    playback_rate: 1.0
    wait_for_subscribers: 0
    use_recorded_stamps: true
    reliable: false
    device_retry_s: 2.0
