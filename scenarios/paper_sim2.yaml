# The paper's Simulation 2 scenario: every field, as 'scilc show-scenario sim2' prints it.
# Run it with: scilc sim2 --scenario scenarios/paper_sim2.yaml
# number of trials
iterations: 30
# seeds everything drawn at random (Gaussian periods, warps, sensor noise)
seed: 0
# a run stops when max_error turns non-finite or exceeds this
divergence_max_error: 10.0
# the learning: alignment, law, memory, grid, filters
ilc:
  # alignment: 'stretch' (the paper), 'zero-fill' (Li, Xu & Huang) or
  # 'phase' (each trial by the phase it followed, estimated after it by DTW)
  method: stretch
  # learning law, from the registry scilc_drake.core.ilc.laws.LAWS: Simulation
  # I 'd-type' (eq. 23); Simulation II 'impedance-inverse' (recommended) or
  # 'eq27' (the paper's, as printed)
  law: impedance-inverse
  # m: the law averages and learns from the last m + 1 trials
  memory_m: 4
  # beta_0 .. beta_m
  learning_rates: [0.25, 0.2, 0.18, 0.16, 0.14]
  # the learning s-grid's step (s)
  grid_step_s: 0.01
  # learner and loggers sampling period (s); 0 samples once per integrator step
  sample_period_s: 0.0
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
# the model-based laws' weights, step, filter and model error
model_law:
  # norm-optimal: the weight w on the input change, relative to the nominal
  # trial model's largest gain squared; the error left per iteration where
  # the model's gain is largest is w / (1 + w) (smaller: faster, trusts the
  # model more)
  input_change_weight: 0.01
  # gradient: the step in units of 1 / sigma^2 (0 < step < 2 is monotone in
  # the model)
  gradient_step: 1.0
  # inverse: the Q-filter's cutoff (Hz on the s-grid) on the inverted model's
  # input change
  inverse_filter_cutoff_hz: 2.0
  # the model's gain as a multiple of the scenario's own (the model-error
  # studies: 1.2 is 20 % too high, 0.5 half); 1 is the scenario's model
  model_gain_factor: 1.0
# Td, the trials' periods (the paper's Table I) and how a trial varies
periods:
  # Td (s), the desired task's period
  desired_period_s: 10.0
  # T_1, T_2, ...: 'gaussian' (T_i ~ N(mean_s, std_s), drawn from the seed)
  # or 'table1' (the paper's Table I); listed_s, when not empty, replaces it
  schedule: table1
  mean_s: 10.0
  std_s: 0.5
  # explicit periods (s), one per iteration at least
  listed_s: []
  # how an iteration varies: 'speed' (another pace), 'truncation' (cut short
  # or run long) or 'warp' (the pace changes within the trial)
  variation: speed
  # variation 'warp': the size sum |b_k| of each trial's time warp (0: the
  # uniform pace of 'speed'; below 1) and its number of harmonics K
  warp_size: 0.0
  warp_harmonics: 3
# what the robot knows of T_i while a trial runs
period_knowledge:
  # 'oracle' (T_i, given before the trial: the paper), 'oracle-phase' (the
  # trial's phase map s_i(t) is given before it: under the 'warp' variation
  # it plays at the human's warp and learns with it), 'predicted' (it plays
  # at a period predicted from the trials before; the trial ends when the
  # human's motion ends, at T_i, and T_i is what it learns with) or 'online'
  # (it estimates the task's phase while the trial runs and plays the
  # reference at that phase, starting at the predicted rate)
  kind: oracle
  # the prediction: 'last' (T_{i-1}) or 'mean' (of the trials before); Td for
  # the first
  predictor: last
  # kind 'online': the phase estimator
  online:
    # the estimate's update period (a sensor's rate) (s)
    update_period_s: 0.01
    # the alpha-beta tracker's position gain (beta = alpha^2 / (2 - alpha))
    alpha: 0.2
    # the nearest-point search's half-width around the predicted phase (s)
    window_s: 0.5
    # the measurement's noise, in units of the template's spread per axis
    measurement_std: 0.05
    # the prior's spread around the predicted phase (s)
    prior_std_s: 0.1
    # the phase rate's bounds, as fractions of the nominal Td / T
    rate_min: 0.5
    rate_max: 2.0
# the integrator: Drake's SimulatorConfig (error-controlled RK3)
simulator:
  # the integrator (Drake's GetIntegrationSchemes())
  integration_scheme: runge_kutta3
  # the largest step it takes (s)
  max_step_size: 0.1
  # the error control's target accuracy (relative)
  accuracy: 0.001
  # false: fixed steps of max_step_size
  use_error_control: true
  # a trial starts at t = 0 (s); must be 0
  start_time: 0.0
  # 0: as fast as possible; 1: real time (Meshcat)
  target_realtime_rate: 0.0
  # publish at every step (loggers sample anyway)
  publish_every_time_step: false
# the human partner: stiffness and desired path
human:
  # the diagonal of K_h (N/m), one entry per task coordinate
  stiffness: [0.12, 0.14]
  # X_h, the human's desired path, in task time and task coordinates;
  # untagged: an ellipse, or !LissajousTrajectory {...}
  path:
    center_m: [0.4, 0.0]
    semi_axes_m: [0.2, 0.2]
    angular_rate: 0.6283185307179586
    first_axis: []
    second_axis: []
# the arm: model file, packages, base pose, end effector, task joints, the
# start posture's guess (the paper arm's [1.4, -2.8] rad by default)
robot:
  # the arm's URDF or SDF: a file path or a package://NAME/... URL; empty is the
  # bundled paper arm (urdf/two_link_arm.urdf)
  model: ''
  # package name -> folder, for package:// URLs (example-robot-data is found
  # by itself when the wheel is installed)
  packages: {}
  # the frame welded to the world, at this position (m) and roll-pitch-yaw (deg)
  base_frame: base
  base_position_m: [0.0, 0.0, 0.0]
  base_rpy_deg: [0.0, 0.0, 0.0]
  # where the human holds the arm: a frame, and a point fixed in it (m)
  end_effector_frame: end_effector
  end_effector_offset_m: [0.0, 0.0, 0.0]
  # the joints the task uses, in order; empty means every joint that moves.
  # Other joints are welded at fixed_joint_positions (rad or m; 0 if absent)
  task_joints: []
  fixed_joint_positions: {}
  # joint angles (rad) that start the start point's inverse kinematics (they
  # pick the branch), one per task joint in the plant's order; empty: the
  # model's default positions
  start_joint_guess: [1.4, -2.8]
  # drop <collision> elements before parsing (no contact here; Drake cannot
  # make proximity geometry from .stl/.dae meshes)
  drop_collision_geometry: true
# the impedance controller
controller:
  # the diagonals of K_p (N/m) and K_v (N s/m), one entry per task coordinate
  stiffness: [20.0, 30.0]
  damping: [6.8, 7.5]
  # Lambda (1/s): how fast the controller pulls the arm onto the model (7) at a
  # trial's start; it fades (time constant constraint_settle_s) to
  # holding_rate, which only has to hold z = 0 once it is reached
  constraint_rate: 100.0
  holding_rate: 10.0
  constraint_settle_s: 0.1
  # redundant arms: the null-space posture term's stiffness (1/s^2) and damping
  # (1/s), pulling towards the start posture without disturbing the task
  posture_stiffness: 25.0
  posture_damping: 10.0
  # the run stops when the smallest singular value of J (m/rad) falls below this
  singular_value_min: 0.001
# the task's coordinates, start point and first reference
task:
  # task coordinates: world axes 'xz' (the paper's plane), 'xy', 'yz' or 'xyz'
  space: xz
  # A: every trial starts here, at rest (m, task coordinates)
  start_point_m: [0.6, 0.0]
  # X_r(1), the robot's reference in the first trial (task time and
  # coordinates; untagged: an ellipse, or !LissajousTrajectory {...})
  first_reference:
    center_m: [0.5, 0.0]
    semi_axes_m: [0.1, 0.12]
    angular_rate: 0.6283185307179586
    first_axis: []
    second_axis: []
# Meshcat's drawing
visualization:
  # the force arrow's length per newton (m/N)
  force_arrow_m_per_n: 10.0
# the disturbances of what the robot measures (a force sensor, ...)
disturbances:
  # The force sensor between the human and what the controller and learner see.
  force_sensor:
    # off (the paper): the controller and the learner see the exact force
    enabled: false
    # white noise, standard deviation per axis (N), and a constant bias (N);
    # empty lists are zero
    noise_std_n: []
    bias_n: []
    # sample-and-hold rate (Hz), an optional first-order low-pass (Hz, 0 = none),
    # and the bandwidth of the filtered derivative the controller uses (Hz)
    rate_hz: 200.0
    lowpass_hz: 0.0
    derivative_hz: 20.0
# the robot over LCM (scilc robot-sim and scilc hardware; sim2 ignores it)
lcm:
  # the LCM URL both processes use (udpm://GROUP:PORT?ttl=0, or memq:// in
  # one process)
  url: udpm://239.255.76.67:7667?ttl=0
  # the driver's channels, and the project's own trial trigger (start, end)
  status_channel: PANDA_STATUS
  command_channel: PANDA_COMMAND
  trial_channel: SCILC_TRIAL
  # the driver's loop rate: status out, commands in (Hz)
  rate_hz: 1000.0
  # a command older than this is dropped by the driver (its --expire_sec)
  expire_s: 0.1
  # the driver's fallback joint damping after an expired command (N m s / rad)
  fallback_damping: 5.0
  # no status for this long: scilc hardware stops commanding and exits
  watchdog_s: 0.1
  # the human's force from tau_ext: the low-pass cutoff (Hz)
  force_filter_cutoff_hz: 30.0
  # robot-sim: the noise of its external-torque estimate (N m per joint)
  external_torque_noise_nm: 0.0
  # the command's limits: per joint (N m, the Panda's) and its rate (N m / s)
  torque_limits_nm: [87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0]
  torque_rate_limit_nm_per_s: 1000.0
  # robot-sim: the rest between the controller's 'ready' and the next start
  rest_s: 0.2
  # how long either process waits for the other (s)
  wait_s: 60.0
