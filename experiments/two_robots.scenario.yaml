# Two robots in one arena for the two-robot leadership run (experiments/two_robots.launch.yaml): poulbot1 in
# corner A, poulbot2 on B's side, each with its own marker colour set; chicks released in the middle, so that
# each imprinted chick may take to either robot.
scenario:
  name: two_robots
  preset: easy
  seed: 5
  robots:
    - {id: poulbot1, x_m: 0.3, y_m: 0.3, heading_rad: 0.785}
    - {id: poulbot2, x_m: 2.4, y_m: 1.8, heading_rad: -2.356}   # at the start of its lane
  chicks:
    count: 6
    mix: {imprinted: 0.7, avoiding: 0.0}
    release: {x_m: 1.5, y_m: 1.5, radius_m: 0.5}
