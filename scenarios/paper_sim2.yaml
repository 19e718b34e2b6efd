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
  # the learning law and its own settings, a variant of the registry
  # scilc_drake.core.ilc.laws.LAWS: !DType {} (eq. 23, Simulation I),
  # !ImpedanceInverse {} (Simulation II, recommended), !Eq27 {} (the paper's,
  # as printed), !NormOptimal {input_change_weight, model_gain_factor},
  # !Gradient {gradient_step, ...}, !Inverse {inverse_filter_cutoff_hz, ...};
  # or its name alone (law: norm-optimal) for its defaults
  law: !ImpedanceInverse {}
  # m: the law averages and learns from the last m + 1 trials
  memory_m: 4
  # beta_0 .. beta_m
  learning_rates: [0.25, 0.2, 0.18, 0.16, 0.14]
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
# Td, the trials' periods (the paper's Table I) and how a trial varies
periods:
  # Td (s), the desired task's period
  desired_period_s: 10.0
  # T_1, T_2, ...: !Gaussian {mean_s, std_s} (T_i ~ N(mean_s, std_s), drawn
  # from the seed), !Table1 {} (the paper's Table I) or !Listed {periods_s}
  # (one per iteration at least); or the name alone (gaussian, table1)
  schedule: !Table1 {}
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
disturbances: {}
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
