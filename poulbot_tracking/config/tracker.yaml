# Parameters of poulbot_tracking's tracker node (ROS params-file format).
/**:
  ros__parameters:
    chick_sigma_m: 0.02
    particles: 200
    alpha_per_s: 0.05
    beta_mps: 0.2
    gamma_per_m: 300.0
    confirm_frames: 3
    coast_timeout_s: 3.0
    hidden_timeout_s: 30.0
    birth_distance_m: 0.06
    split_margin: 0.6
    reacquire_distance_m: 0.2
    impute_masked: true
    impute_fraction: 0.7
    min_real_fraction: 0.1
    impute_rounds: 3
    hidden_follow_robot: true
    hidden_follow_fraction: 0.8
    hidden_speed_sigma_mps: 0.01
    hidden_relative_window_s: 1.0
    hidden_relative_time_s: 0.0
    robot_velocity_time_s: 0.3
    hidden_spacing_m: 0.06
    resolve_crossings: false
    contact_distance_m: 0.04
    separate_distance_m: 0.06
    calibration_file: ''
    seed: 0
    future_stamp_tolerance_s: 1.0
