# The paper's Simulation 1 scenario: every field, as 'scilc show-scenario sim1' prints it.
# Run it with: scilc sim1 --scenario scenarios/paper_sim1.yaml
# number of trials
iterations: 60
# seeds everything drawn at random (Gaussian periods, warps, sensor noise)
seed: 0
# a run stops when max_error turns non-finite or exceeds this
divergence_max_error: 1000.0
# the learning: alignment, law (and its own settings), memory, grid, filters
ilc:
  # alignment: 'stretch' (the paper), 'zero-fill' (Li, Xu & Huang) or
  # 'phase' (each trial by the phase it followed, estimated after it by DTW)
  method: stretch
  # the learning law and its own settings, a variant of the registry
  # scilc_drake.core.ilc.laws.LAWS: !DType {} (eq. 23, Simulation I),
  # !ImpedanceInverse {} (Simulation II, recommended), !Eq27 {} (the paper's,
  # as printed), !NormOptimal {input_change_weight, model_gain_factor},
  # !Gradient {gradient_step, ...}, !Inverse {inverse_filter_cutoff_hz, ...};
  # or its name alone (law: norm-optimal) for its defaults
  law: !DType {}
  # m: the law averages and learns from the last m + 1 trials
  memory_m: 4
  # beta_0 .. beta_m
  learning_rates: [0.2, 0.18, 0.16, 0.14, 0.12]
  # the learning s-grid's step (s)
  grid_step_s: 0.01
  # noise: a zero-phase low-pass (Hz on the s-grid) of the learning signal
  # before the D-type derivative, and the Q-filter on every updated signal;
  # 0 is off (the paper)
  derivative_filter_cutoff_hz: 0.0
  q_filter_cutoff_hz: 0.0
  # method 'phase': the harmonics K of the warp fitted to each trial's DTW path
  phase_harmonics: 8
  # the learned object: 'none' (one signal, the paper), 'rate' (theta_0 +
  # (r - 1) theta_1, r = ds/dt the trial's phase rate: first-order plants)
  # or 'rate2' (+ (r^2 - 1) theta_2 + (dr/dt) theta_3: second order), fitted
  # over the last m + 1 trials (scilc_drake.core.ilc.pace)
  pace_basis: none
  # the fit's ridge on the non-constant terms (>= 0, in units of rate^2:
  # slopes need a spread of the window's rates of about its square root;
  # rate2's four terms from five trials wanted 0.1 in the second-order
  # example)
  pace_ridge: 0.001
  # learner and loggers sampling period (s); 0 samples once per integrator step
  sample_period_s: 0.0
# Td, the trials' periods and how a trial varies
periods:
  # Td (s), the desired task's period
  desired_period_s: 10.0
  # T_1, T_2, ...: !Gaussian {mean_s, std_s} (T_i ~ N(mean_s, std_s), drawn
  # from the seed), !Table1 {} (the paper's Table I) or !Listed {periods_s}
  # (one per iteration at least); or the name alone (gaussian, table1)
  schedule: !Gaussian
    # the mean and the standard deviation of T_i (s)
    mean_s: 10.0
    std_s: 0.5
  # how an iteration varies: !Speed {} (another pace), !Truncation {} (cut
  # short or run long) or !Warp {size, harmonics} (the pace changes within
  # the trial); or the name alone (speed, truncation, warp)
  variation: !Speed {}
# what the robot knows of T_i while a trial runs: !Oracle {} (T_i, given
# before the trial: the paper), !OraclePhase {} (the trial's phase map
# s_i(t) is given before it: under the 'warp' variation it plays at the
# human's warp and learns with it), !Predicted {predictor} (it plays at a
# period predicted from the trials before; the trial ends when the human's
# motion ends, at T_i, and T_i is what it learns with) or !Online
# {predictor, estimator} (it estimates the task's phase while the trial
# runs and plays the reference at that phase, starting at the predicted
# rate); or the kind's name alone (oracle, oracle-phase, predicted, online)
period_knowledge: !Oracle {}
# the integrator: Drake's SimulatorConfig (error-controlled RK3)
simulator:
  # the integrator (Drake's GetIntegrationSchemes())
  integration_scheme: runge_kutta3
  # the largest step it takes (s)
  max_step_size: 0.1
  # the error control's target accuracy (relative)
  accuracy: 1.0e-05
  # false: fixed steps of max_step_size
  use_error_control: true
  # a trial starts at t = 0 (s); must be 0
  start_time: 0.0
  # 0: as fast as possible; 1: real time (Meshcat)
  target_realtime_rate: 0.0
  # publish at every step (loggers sample anyway)
  publish_every_time_step: false
# integrate every trial with fixed steps at the playback's knots: the step
# is ilc.grid_step_s x T_i / Td (stretch, phase) or ilc.grid_step_s
# (zero-fill), in simulator.integration_scheme; false: the simulator
# block's own steps (error control at simulator.accuracy)
step_at_knots: false
# the plant (15)
plant:
  # a and b
  sin_coefficient: 0.5
  cos_coefficient: 0.8
  # B and C
  input_gain: 12.0
  output_gain: 0.05
  # x(0)
  initial_state: 0.0
# y_d, the output it should follow
task:
  # y_d as data: a CSV (header time_s,y; samples over [0, Td]); empty is the
  # paper's y_d(t) = sin(0.5 pi t) + sin(2 pi t / 7)
  desired_output_csv: ''
