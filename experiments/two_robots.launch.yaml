# Two robots as one setting: the leadership test run by one behaviour node per robot, each in its namespace
# (/poulbot1/behavior, /poulbot2/behavior) with its remappings derived and its own start corner and goal:
# poulbot1 leads from A to B and back, poulbot2 from B's side to A's and back, in a lane beside the diagonal. The MuJoCo arena without images (ideal
# perception from its ground truth) keeps it light. `poulbot launch experiments/two_robots.launch.yaml`, with
# `poulbot bag record -o two_robots_bag tracking/chicks vision/robots experiment/events sim/ground_truth` beside
# it; then `poulbot analyze two_robots_bag -o report`: the report's who-follows-whom table says which robot
# each chick followed.
launch:
  name: two_robots
  duration_s: 0            # until both robots' trials are done (stop it then, or give --duration)
robots:
  - {id: poulbot1, start: corner_a, goal: corner_b, markers: 0}
  - {id: poulbot2, start: beside_b, goal: beside_a, markers: 1}   # its own lane, beside the diagonal
nodes:
  - name: mujoco_sim
    package: poulbot_sim
    executable: mujoco_sim
    parameters:
      - $(find-pkg-share poulbot_sim)/config/mujoco_sim.yaml
      - {scenario: $(dirname)/two_robots.scenario.yaml, publish_images: false, real_time_factor: 2.0}
  - name: ground_truth_perception
    package: poulbot_sim
    executable: ground_truth_perception
    parameters:
      - {use_sim_time: true}
  - name: group_stats
    package: poulbot_tracking
    executable: group_stats
    parameters:
      - {use_sim_time: true}
  - name: behavior
    package: poulbot_behavior
    executable: behavior
    robots: each
    on_exit: ignore          # a robot whose trials are done ends its node; the other goes on
    parameters:
      - $(find-pkg-share poulbot_behavior)/config/behavior.yaml
      # Short trials (corners 0.9 m in, a brisk robot, a short rest) so that both robots finish in about a
      # minute of sim time. The group the behaviour sees is every chick, between the two robots: short waits and
      # no fetching and no waiting for a spread group (beyond the arena), or each robot would wait for the other's.
      - {use_sim_time: true, experiment: leadership_test, trials: 2, corner_inset_m: 0.9, speed_mps: 0.15,
         fetch_speed_mps: 0.15, rest_s: 2.0, react_after_s: 3.0, wait_timeout_s: 2.0, fetch_distance_m: 4.0,
         wait_distance_m: 3.5, dispersion_threshold_m: 3.0,
         pose_timeout_s: 1.5, tracking_timeout_s: 1.5}
  # One web monitor for both robots: the arena with both, each robot's behaviour state, and a behaviour panel
  # per robot (a robot selector: its parameters, start / pause / stop); its emergency stop stops both robots.
  # Port: any free one (0), logged as "web monitor on http://...".
  - name: web_monitor
    package: poulbot_monitor
    executable: web_monitor
    robots: all
    parameters:
      - {use_sim_time: true, port: 0, behavior_node: "/{robot}/behavior"}
