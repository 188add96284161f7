# Parameters of poulbot_tracking's tracker node (ROS params-file format). Sizes are in body lengths or
# animal weights of the animal model the tracker learns from the footage (animal_length_m and animal_weight
# given > 0 win over it).
/**:
  ros__parameters:
    animals: 0
    animal_length_m: 0.0
    animal_weight: 0.0
    animal_memory_s: 30.0
    prior_sigma_scale: 1.15
    prior_strength: 2.0
    prune_fraction: 0.005
    merge_radius_lengths: 0.66
    particles: 200
    alpha_per_s: 0.05
    motion_scale: 2.5
    filter_speed_lengths_per_s: 2.2
    filter_gamma_per_length: 27.0
    filter_initial_sigma_lengths: 0.11
    filter_initial_speed_lengths_per_s: 0.55
    confirm_frames: 3
    coast_timeout_s: 3.0
    hidden_timeout_s: 30.0
    birth_distance_lengths: 0.66
    birth_min_fraction: 0.3
    split_margin: 0.6
    max_jump_lengths: 1.65
    reacquire_distance_lengths: 2.2
    hidden_margin_lengths: 0.88
    impute_masked: true
    impute_fraction: 0.7
    min_real_fraction: 0.1
    impute_rounds: 3
    hidden_follow_robot: true
    hidden_follow_fraction: 0.8
    hidden_speed_lengths_per_s: 0.11
    hidden_relative_window_s: 1.0
    hidden_relative_time_s: 0.0
    robot_velocity_time_s: 0.3
    hidden_spacing_lengths: 0.66
    resolve_crossings: false
    contact_distance_lengths: 0.44
    separate_distance_lengths: 0.66
    crossing_margin: 0.5
    max_contact_s: 1.0
    confidence_time_s: 2.0
    animal_height_m: 0.04
    calibration_file: ''
    seed: 0
    future_stamp_tolerance_s: 1.0
