# The demo experiment, in closed loop: the MuJoCo arena (8 chicks, one robot, the overhead camera); the
# detector finds the robot's markers and the chicks' foreground in the camera images, with the calibration
# that `make demo` computes first (POULBOT_CALIBRATION); the tracker follows every chick (VB-GMM seeded by
# particle filters) and publishes the group's statistics; the behaviour node runs the leadership test from the
# robot's detected pose and the tracked group (short trials, corner to corner and back, waiting, calling and
# fetching when the group lags); a CSV log of the group and a camera snapshot every 10 sim seconds. Run it with `make demo`, or `poulbot launch
# experiments/demo.launch.yaml` after `poulbot calibrate --simulate ... -o FILE` and POULBOT_CALIBRATION=FILE.
launch:
  name: demo
  duration_s: 40
  output_dir: runs
nodes:
  - name: mujoco_sim
    package: poulbot_sim
    executable: mujoco_sim
    parameters:
      - $(find-pkg-share poulbot_sim)/config/mujoco_sim.yaml
      - {scenario: group_test, real_time_factor: 2.0, snapshot_period_s: 10.0, snapshot_dir: $(run_dir)/frames}
  - name: detector
    package: poulbot_vision
    executable: detector
    parameters:
      - $(find-pkg-share poulbot_vision)/config/detector.yaml
      - {use_sim_time: true, calibration_file: $(env POULBOT_CALIBRATION)}
  - name: tracker
    package: poulbot_tracking
    executable: tracker
    parameters:
      - $(find-pkg-share poulbot_tracking)/config/tracker.yaml
      - {use_sim_time: true, calibration_file: $(env POULBOT_CALIBRATION)}
  - name: behavior
    package: poulbot_behavior
    executable: behavior
    parameters:
      - $(find-pkg-share poulbot_behavior)/config/behavior.yaml
      # The leadership test with short trials (corners 1 m in, a faster robot, a short rest), so that the demo
      # shows some; perception lags more in sim seconds when the simulation runs faster than real time on a busy
      # machine, hence the longer staleness timeouts.
      - {use_sim_time: true, experiment: leadership_test, trials: 3, corner_inset_m: 1.0, speed_mps: 0.15,
         fetch_speed_mps: 0.15, rest_s: 2.0, react_after_s: 3.0, wait_timeout_s: 3.0, pose_timeout_s: 1.5,
         tracking_timeout_s: 1.5, trace_csv: $(run_dir)/behavior_trace.csv}
  - name: group_logger
    package: poulbot_monitor
    executable: group_logger
    parameters:
      - {use_sim_time: true, output_csv: $(run_dir)/group.csv}
