# Parameters of poulbot_audio's call_detector node (ROS params-file format).
/**:
  ros__parameters:
    band_low_hz: 2500.0
    band_high_hz: 5000.0
    on_db: 12.0
    off_db: 6.0
    drop_db: 20.0
    tonality_db: 6.0
    min_duration_s: 0.025
    source_height_m: 0.05
    grid_step_m: 0.02
    speed_of_sound_mps: 343.0
    clutter_probability: 0.05
    min_probability: 0.5
    calling_window_s: 1.0
    reliable: false
