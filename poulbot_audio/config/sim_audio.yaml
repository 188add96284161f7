# Parameters of poulbot_audio's sim_audio node (ROS params-file format).
/**:
  ros__parameters:
    sample_rate_hz: 48000
    block_size: 2400
    noise_rms: 0.003
    reverberation: false
    isolation_distance_m: 0.5
    company_distance_m: 0.25
    distress_rate_hz: 4.0
    pleasure_rate_hz: 0.4
    robot_ids: [poulbot1]
    reliable: false
    seed: 0
