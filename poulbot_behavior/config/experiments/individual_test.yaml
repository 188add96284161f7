# The paper's individual test (Gribovskiy et al. 2010, VI-A): one chick in the arena; the robot random-walks at
# 8 cm/s, "a speed comfortable for chicks", shows its colour pattern and calls, and reacts to nothing the chicks
# do, for a set duration. Trajectories are analysed afterwards (time active, chick-robot distance, heading).
# Every $name below is a live-tunable parameter of the behaviour node; the values here are this experiment's.
experiment:
  name: individual_test
  description: random walk with pattern and call, reacting to nothing, for a set duration
  trials: 1
  duration_s: $experiment_duration_s
  require_tracking: true     # the recording needs the tracking: no tracking, no experiment

parameters:
  experiment_duration_s: 600.0
  speed_mps: 0.08
  turn_rate_radps: 1.0
  mean_run_s: 4.0
  wall_margin_m: 0.35
  led_pattern: imprinting
  led_red: 1.0
  led_green: 0.0
  led_blue: 0.0
  led_intensity: 1.0
  led_blink_period_s: 0.0
  call_sound: maternal
  call_volume: 0.8
  call_duration_s: 0.3
  call_rate_hz: 1.0

primitives:
  walk: {primitive: random_walk, speed_mps: $speed_mps, turn_rate_radps: $turn_rate_radps,
         mean_run_s: $mean_run_s, wall_margin_m: $wall_margin_m}
  pattern: {primitive: colour_pattern, pattern_name: $led_pattern, red: $led_red, green: $led_green,
            blue: $led_blue, intensity: $led_intensity, blink_period_s: $led_blink_period_s}
  call: {primitive: calling, sound_name: $call_sound, volume: $call_volume, duration_s: $call_duration_s,
         repetition_rate_hz: $call_rate_hz}

# No layers and no transitions: nothing the chicks do changes what the robot does (the safety layer, which
# is not part of the experiment, still stops it for a chick right in front of it).
initial: walking
states:
  walking:
    do: [walk, pattern, call]
