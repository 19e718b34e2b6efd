# The Q-filter trade-off: Simulation II (the paper's arm, Table I)
# through a noisy force sensor (200 Hz; white noise 4 % and 20 % of
# iteration 1's peak force, 0.0239 N, per axis; no bias: a bias only adds
# K_h^-1 b to the floor),
# with the Q-filter u_{i+1} = Q(Phi{u} + sum beta L) off (0) or at a cutoff
# of 1-5 Hz on the s-grid; 2 seeds of the sensor's noise, 20 iterations.
# Run it with: scilc sweep studies/q_filter_tradeoff.yaml --out results/q_filter
simulation: sim2
scenario: paper_sim2
set:
  iterations: 20
  force_sensor.enabled: true
  force_sensor.rate_hz: 200.0
axes:
  force_sensor.noise_std_n: [[0.00096, 0.00096], [0.0048, 0.0048]]
  q_filter_cutoff_hz: [0.0, 1.0, 2.0, 5.0]
  seed: {range: [0, 2]}
