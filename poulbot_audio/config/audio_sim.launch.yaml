# The audio chain on the kinematic simulated arena: arena_sim moves the chicks (and a still robot) and publishes
# sim/ground_truth; ground_truth_perception turns it into tracking/chicks; sim_audio renders the chicks' calls
# at the 8 microphones; call_detector detects, localises and attributes them (audio/calls,
# audio/tracked_chicks). Run: poulbot launch poulbot_audio/config/audio_sim.launch.yaml
launch:
  name: audio_sim
  duration_s: 30
  output_dir: runs
nodes:
  - name: arena_sim
    package: poulbot_sim
    executable: arena_sim
    parameters:
      - $(find-pkg-share poulbot_sim)/config/arena_sim.yaml
      - {chick_count: 6, real_time_factor: 1.0}
  - name: ground_truth_perception
    package: poulbot_sim
    executable: ground_truth_perception
    parameters:
      - $(find-pkg-share poulbot_sim)/config/ground_truth_perception.yaml
      - {use_sim_time: true}
  - name: sim_audio
    package: poulbot_audio
    executable: sim_audio
    parameters:
      - $(find-pkg-share poulbot_audio)/config/sim_audio.yaml
      - {use_sim_time: true}
  - name: call_detector
    package: poulbot_audio
    executable: call_detector
    parameters:
      - $(find-pkg-share poulbot_audio)/config/call_detector.yaml
      - {use_sim_time: true}
