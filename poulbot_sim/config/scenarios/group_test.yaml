# Several chicks, one robot: the paper's group (leadership) test. Robot and chicks released in corner A; the
# robot heads for corner B and the group follows, or not.
scenario:
  name: group_test
  preset: easy  # easy (ideal camera, identical chicks) | lab (the paper's arena) | hard; see poulbot.sim.presets
  seed: 1
  camera: {width_px: 1032, height_px: 778, rate_hz: 10, height_m: 2.6, fovy_deg: 64}
  physics: {time_step_s: 0.005, control_rate_hz: 50}
  robots:
    - {id: poulbot1, x_m: 0.3, y_m: 0.3, heading_rad: 0.785}
  chicks:
    count: 8
    mix: {imprinted: 0.8, avoiding: 0.0}
    release: {x_m: 0.45, y_m: 0.45, radius_m: 0.2}
