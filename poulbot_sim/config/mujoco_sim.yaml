# Parameters of poulbot_sim's mujoco_sim node (ROS params-file format). Camera and population come from the
# scenario file (config/scenarios/); the camera_* parameters override the scenario's camera when non-zero.
/**:
  ros__parameters:
    scenario: group_test
    preset: ""  # easy | lab | hard; empty = $POULBOT_SIM_PRESET or the scenario file's preset
    seed: -1
    chick_count: -1
    real_time_factor: 1.0
    publish_images: true
    camera_width_px: 0
    camera_height_px: 0
    camera_rate_hz: 0.0
    camera_height_m: 0.0
    camera_fovy_deg: 0.0
    camera_distortion: [0.0, 0.0, 0.0, 0.0, 0.0]
    image_noise_sigma: -1.0
    image_blur_sigma_px: -1.0
    max_linear_mps: 0.3
    max_angular_radps: 3.0
    max_linear_accel_mps2: 0.5
    command_timeout_s: 0.5
    snapshot_period_s: 0.0
    snapshot_dir: ""
    state_rate_hz: 10.0
