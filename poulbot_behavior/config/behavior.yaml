# Parameters of poulbot_behavior's behavior node (ROS params-file format). The experiment file
# (config/experiments/<name>.yaml) gives the values of the parameters it uses; a value set here or with -p
# overrides the experiment's. Only the node's own settings and the safety limits are set here.
/**:
  ros__parameters:
    experiment: individual_test
    robot_id: poulbot1
    control_rate_hz: 20.0
    autostart: true
    seed: 0
    pose_timeout_s: 0.5
    tracking_timeout_s: 0.5
    chick_stop_distance_m: 0.005
    chick_slow_distance_m: 0.02
    max_linear_mps: 0.2
    max_angular_radps: 2.0
    max_linear_accel_mps2: 0.3
    max_angular_accel_radps2: 4.0
