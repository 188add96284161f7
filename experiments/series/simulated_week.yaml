# A test series in the simulator: six individual tests (five chicks, one tested twice) and two leadership
# tests, with the chicks' records. `poulbot series run experiments/series/simulated_week.yaml -o runs/week`,
# then `poulbot analyze runs/week -o runs/week_report`. On the lab PC: backend launch and a launch YAML per type.
series:
  name: simulated_week
  date: 2026-12-21
  backend: simulator
  seed: 4
  pause_s: 1.0          # in the lab: the minutes a chick rests between tests
  dt_s: 0.2             # simulator step
chicks:
  - {id: C01, hatch_date: 2026-12-18, stimulus: red_robot, group: A, sim_class: imprinted}
  - {id: C02, hatch_date: 2026-12-18, stimulus: red_robot, group: A, sim_class: imprinted}
  - {id: C03, hatch_date: 2026-12-19, stimulus: none, group: B, sim_class: non_imprinted}
  - {id: C04, hatch_date: 2026-12-19, stimulus: none, group: B, sim_class: avoiding}
  - {id: C05, hatch_date: 2026-12-19, stimulus: red_robot, group: A, sim_class: imprinted}
trials:
  - {type: individual, chicks: [C01], duration_s: 45}
  - {type: individual, chicks: [C02], duration_s: 45}
  - {type: individual, chicks: [C03], duration_s: 45, repeat: 2}
  - {type: individual, chicks: [C04], duration_s: 45}
  - {type: individual, chicks: [C05], duration_s: 45}
  - {pause_s: 2.0}
  - {type: leadership, chicks: [C01, C02, C05], duration_s: 120, parameters: {trials: 2}}
  - {type: leadership, chicks: [C01, C02, C03, C04, C05], duration_s: 120, parameters: {trials: 2}}
