# The paper's group (leadership) test (Gribovskiy et al. 2010, VI-B; DESIGN.md "Group test"): robot and chicks
# released in corner A; the robot heads for corner B. When the group lags (robot-group distance) or spreads
# (dispersion) past its threshold, the robot stops, calls and waits for the group to join (for a while: chicks
# that never follow must not hold it for ever); if the group is far behind, it goes back to fetch it. In the corner it rests for a set time, then leads the
# group back to A: N trials, back and forth. Every $name is a live-tunable parameter of the behaviour node.
experiment:
  name: leadership_test
  description: lead the group from corner A to corner B and back; wait, call or fetch when it lags or spreads
  trials: $trials
  start: $start_point        # each robot its own: a robot released in B starts with start_point: corner_b
  goal: $goal_point
  alternate: true            # trial 2 goes from B back to A, and so on
  corner_inset_m: $corner_inset_m
  require_tracking: true

parameters:
  trials: 4
  start_point: {value: corner_a, description: "where trial 1 starts (corner_a, corner_b, centre, or a point below)"}
  goal_point: {value: corner_b, description: "where trial 1 leads the group (corner_a, corner_b, centre, ...)"}
  corner_inset_m: 0.3
  speed_mps: 0.08
  fetch_speed_mps: 0.08
  arrival_radius_m: 0.15
  wait_distance_m: 0.6
  fetch_distance_m: 1.2
  dispersion_threshold_m: 0.6
  group_near_m: 0.4
  wait_timeout_s: 15.0
  react_after_s: 5.0
  rest_s: 20.0
  avoid_distance_m: 0.0       # obstacle-avoidance layer off: see layers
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

# A second robot's lane: parallel to the A-B diagonal, 0.42 m to its side, so that two robots leading from
# opposite corners (start_point / goal_point) pass each other instead of meeting head on.
points:
  beside_a: [1.2, 0.6]
  beside_b: [2.4, 1.8]

thresholds:                  # reported in behavior/status and as events when crossed
  group_lagging: robot_group_distance_m > $wait_distance_m
  group_dispersed: group_dispersion_m > $dispersion_threshold_m
  group_far: robot_group_distance_m > $fetch_distance_m

primitives:
  lead: {primitive: goal_following, target: goal, speed_mps: $speed_mps, arrival_radius_m: $arrival_radius_m}
  wait_for_group: {primitive: wait, join_distance_m: $group_near_m}
  fetch_group: {primitive: fetch, near_distance_m: $group_near_m, speed_mps: $fetch_speed_mps}
  rest_in_corner: {primitive: rest, duration_s: $rest_s}
  pattern: {primitive: colour_pattern, pattern_name: $led_pattern, red: $led_red, green: $led_green,
            blue: $led_blue, intensity: $led_intensity, blink_period_s: $led_blink_period_s}
  call: {primitive: calling, sound_name: $call_sound, volume: $call_volume, duration_s: $call_duration_s,
         repetition_rate_hz: $call_rate_hz}

# Above the states: turn away from anything ahead that is not a wall (another robot, an object), closer than
# avoid_distance_m. Off (0) by default: imprinted chicks keep close round the robot, and turning away from each
# keeps it turning on the spot; the safety layer instead slows the robot near a chick ahead and stops it short of
# touching one.
layers:
  - {primitive: obstacle_avoidance, when: front_obstacle_m < $avoid_distance_m and not at_goal, hold_s: 0.2,
     avoid_distance_m: $avoid_distance_m, stop_distance_m: $avoid_distance_m, speed_mps: $speed_mps}

initial: leading
states:
  leading:
    do: [lead, pattern]
    transitions:
      - {when: at_goal, to: resting, end_trial: true}
      # React only after leading a while, so that a group that never gathers still gets led somewhere.
      - {when: group_far and elapsed_s > $react_after_s, to: fetching}
      - {when: group_lagging and elapsed_s > $react_after_s, to: waiting}
      - {when: group_dispersed and elapsed_s > $react_after_s, to: waiting}
  waiting:
    do: [wait_for_group, pattern, call]
    transitions:
      - {when: group_near and not group_dispersed, to: leading}   # the group has joined
      - {when: group_far, to: fetching}
      - {when: elapsed_s > $wait_timeout_s, to: leading}          # some never come: lead on with the rest
  fetching:
    do: [fetch_group, pattern, call]
    transitions:
      - {when: done, to: leading}
  resting:
    do: [rest_in_corner, pattern]
    transitions:
      - {when: done, to: leading, start_trial: true}
