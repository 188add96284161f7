# One chick, one robot: the paper's individual test. The robot random-walks showing the imprinting pattern
# and calling; the chick's class decides whether it follows, stays, or avoids.
scenario:
  name: individual_test
  preset: easy  # easy (ideal camera, identical chicks) | lab (the paper's arena) | hard; see poulbot.sim.presets
  seed: 1
  robots:
    - {id: poulbot1, x_m: 1.5, y_m: 1.5, heading_rad: 0.0}
  chicks:
    count: 1
    mix: {imprinted: 0.6, avoiding: 0.15}
    release: {x_m: 1.2, y_m: 1.2, radius_m: 0.05}
