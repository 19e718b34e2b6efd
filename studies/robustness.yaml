# What breaks the methods when the human is a real partner (scilc robustness):
# Simulation I, Simulation II (the paper's arm) and the Panda, each with the
# methods stretch, zero-fill and phase, against disturbances: none; a pace
# that changes within the trial (warp 0.3 and 0.6); a robot that does not
# know T_i (predicted from the last trial, or the phase estimated online); a
# warp with the online phase; a noisy force sensor (two levels: white noise
# 4 % and 20 % of iteration 1's peak force without noise, 0.0239 N on the
# paper's arm and 20 N on the Panda, per axis, a bias of half that on the
# first axis, 200 Hz; not in Simulation I: it has no force); and all together
# (with a predicted period, and with the online phase).
# Each run also goes to a folder of its name; robustness.md fills
# templates/robustness.md. Run it with: scilc robustness (about 30 min on two
# cores); try it smaller first, e.g. --iterations 5 --only simulation=sim2
part_axis: simulation
keep_trajectories: true
run: "{simulation}_{method}_{disturbance}"
shared:  # not read: the anchors the parts share
  methods: &methods [stretch, zero-fill, phase]
  pace: &pace  # the disturbances of every simulation
    none: {}
    warp 0.3: {variation: warp, warp_size: 0.3}
    warp 0.6: {variation: warp, warp_size: 0.6}
    predicted T_i: {period_knowledge: predicted, period_predictor: last}
    online phase: {period_knowledge: online, period_predictor: last}
    warp 0.3 + online phase:
      {variation: warp, warp_size: 0.3, period_knowledge: online, period_predictor: last}
parts:
  sim1:
    simulation: sim1
    set: {iterations: 60}
    axes:
      disturbance:
        <<: *pace
        all (warp 0.3, predicted, noise low):
          {variation: warp, warp_size: 0.3, period_knowledge: predicted,
           period_predictor: last}
        all online (warp 0.3, online phase, noise low):
          {variation: warp, warp_size: 0.3, period_knowledge: online,
           period_predictor: last}
      method: *methods
    cost: 1
  sim2:
    simulation: sim2
    set: {iterations: 30}
    axes:
      disturbance:
        <<: *pace
        noise low: &sim2_noise_low
          force_sensor.enabled: true
          force_sensor.noise_std_n: [0.000956, 0.000956]  # 4 % of 0.0239 N
          force_sensor.bias_n: [0.000478, 0.0]
          force_sensor.rate_hz: 200.0
        noise high:
          force_sensor.enabled: true
          force_sensor.noise_std_n: [0.00478, 0.00478]  # 20 % of 0.0239 N
          force_sensor.bias_n: [0.00239, 0.0]
          force_sensor.rate_hz: 200.0
        all (warp 0.3, predicted, noise low):
          <<: *sim2_noise_low
          variation: warp
          warp_size: 0.3
          period_knowledge: predicted
          period_predictor: last
        all online (warp 0.3, online phase, noise low):
          <<: *sim2_noise_low
          variation: warp
          warp_size: 0.3
          period_knowledge: online
          period_predictor: last
      method: *methods
    cost: 5
  panda:
    simulation: sim2
    scenario: panda_circle
    set: {iterations: 20}
    axes:
      disturbance:
        <<: *pace
        noise low: &panda_noise_low
          force_sensor.enabled: true
          force_sensor.noise_std_n: [0.8, 0.8, 0.8]  # 4 % of 20 N
          force_sensor.bias_n: [0.4, 0.0, 0.0]
          force_sensor.rate_hz: 200.0
        noise high:
          force_sensor.enabled: true
          force_sensor.noise_std_n: [4.0, 4.0, 4.0]  # 20 % of 20 N
          force_sensor.bias_n: [2.0, 0.0, 0.0]
          force_sensor.rate_hz: 200.0
        all (warp 0.3, predicted, noise low):
          <<: *panda_noise_low
          variation: warp
          warp_size: 0.3
          period_knowledge: predicted
          period_predictor: last
        all online (warp 0.3, online phase, noise low):
          <<: *panda_noise_low
          variation: warp
          warp_size: 0.3
          period_knowledge: online
          period_predictor: last
      method: *methods
    cost: 40
metrics: [iterations, iterations_to_5pct, stays_below_5pct_from, converged_from,
          tail_ratio, final_max_error, first_max_force, largest_phase_error_s,
          largest_online_phase_error_s]
report:
  template: robustness.md
  file: robustness.md
  number_format: .3g
  finished_only: true  # a run that stopped (left the joint limits) shows no metrics
  tables:
    runs:
      columns:
        - [simulation, simulation]
        - [disturbance, disturbance]
        - [method, method]
        - [first <= 5 %, iterations_to_5pct]
        - [stays <= 5 % from, stays_below_5pct_from]
        - [tail / iteration 1, tail_ratio]
        - [status, status | ok_or_stopped]
files:
  robustness_sim1.png:
    {draw: error_curves, where: {simulation: sim1}, panel: method, line: disturbance,
     title: sim1}
  robustness_sim2.png:
    {draw: error_curves, where: {simulation: sim2}, panel: method, line: disturbance,
     title: sim2}
  robustness_panda.png:
    {draw: error_curves, where: {simulation: panda}, panel: method, line: disturbance,
     title: panda}
