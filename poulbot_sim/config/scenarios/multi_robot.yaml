# Several chicks, several robots: each robot has its own marker colour set (by index, see
# poulbot.robot.body.MARKER_COLOUR_SETS) and its own namespace.
scenario:
  name: multi_robot
  preset: easy  # easy (ideal camera, identical chicks) | lab (the paper's arena) | hard; see poulbot.sim.presets
  seed: 2
  robots:
    - {id: poulbot1, x_m: 0.3, y_m: 0.3, heading_rad: 0.785}
    - {id: poulbot2, x_m: 2.7, y_m: 2.7, heading_rad: -2.356}
  chicks:
    count: 12
    mix: {imprinted: 0.6, avoiding: 0.15}
    release: {x_m: 1.5, y_m: 1.5, radius_m: 0.4}
