# The Panda of panda_circle.yaml with a human as a real partner: the pace
# changes within each trial (warp 0.2), the robot does not know how long a
# trial will last (it estimates the task's phase online), and it feels the
# human through the Panda's own external-force estimate, noisy and biased.
# The learning that copes: method 'phase' (each trial aligned by the phase
# it followed) with period knowledge 'online' (the reference played at the
# estimated phase), and a Q-filter against the noise.
# Run it with: scilc sim2 --scenario scenarios/panda_realistic.yaml
#
# The sensor (disturbances.force_sensor below: given, so on) is ASSUMED, not measured: the
# Panda's external wrench estimate (libfranka's O_F_ext_hat_K, from its joint
# torque sensors and model, at the 1 kHz of its control interface) taken as
# white noise of 0.5 N per axis, a bias of about 1 N that the model error
# leaves after taring, and a 30 Hz low-pass. These are of the order users
# report for torque-sensor-based estimates, not a datasheet figure; a wrist
# F/T sensor (e.g. an ATI Mini45) is an order of magnitude quieter. Change
# them to your robot's.
iterations: 20
divergence_max_error: 1.0
ilc:
  method: phase
  law: impedance-inverse
  # a zero-phase low-pass on every updated reference (Hz on the s-grid): the
  # path's content is below 1 Hz at Td = 10 s
  q_filter_cutoff_hz: 2.0
periods:
  schedule: table1
  variation: !Warp {size: 0.2}
period_knowledge: !Online {predictor: last}
human:
  stiffness: [300.0, 300.0, 300.0]
  # the human's circle: centre 0.45 m in front of the base, 0.45 m up, in a
  # plane tilted 20 degrees back from the vertical
  path:
    center_m: [0.45, 0.0, 0.45]
    semi_axes_m: [0.15, 0.15]
    angular_rate: 0.6283185307179586
    first_axis: [0.0, 1.0, 0.0]
    second_axis: [0.3420201433256687, 0.0, 0.9396926207859084]
robot:
  model: package://example-robot-data/robots/panda_description/urdf/panda.urdf
  base_frame: panda_link0
  end_effector_frame: panda_hand_tcp
  task_joints: [panda_joint1, panda_joint2, panda_joint3, panda_joint4,
                panda_joint5, panda_joint6, panda_joint7]
  fixed_joint_positions: {panda_finger_joint1: 0.02, panda_finger_joint2: 0.02}
  # the Panda's 'ready' posture (rad): starts the inverse kinematics of A
  start_joint_guess: [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]
controller:
  stiffness: [600.0, 600.0, 600.0]
  damping: [120.0, 120.0, 120.0]
  posture_stiffness: 25.0
  posture_damping: 10.0
task:
  space: xyz
  # A: where the human takes the hand, the start of both paths
  start_point_m: [0.45, 0.15, 0.45]
  # X_r(1): what the robot starts with, a smaller ellipse in the same plane
  # that starts where the circle does (as the paper's: both start at A)
  first_reference:
    center_m: [0.45, 0.05, 0.45]
    semi_axes_m: [0.1, 0.12]
    angular_rate: 0.6283185307179586
    first_axis: [0.0, 1.0, 0.0]
    second_axis: [0.3420201433256687, 0.0, 0.9396926207859084]
visualization:
  force_arrow_m_per_n: 0.01
disturbances:
  force_sensor:
    noise_std_n: [0.5, 0.5, 0.5]
    bias_n: [1.0, -0.5, 1.0]
    rate_hz: 1000.0
    lowpass_hz: 30.0
    derivative_hz: 20.0
