# Simulation II on a Franka Panda (example-robot-data's URDF): a person guides
# the hand around a 15 cm circle in front of the robot, in 3-D.
# Run it with: scilc sim2 --scenario scenarios/panda_circle.yaml
# (needs the optional extra: pip install 'scilc-drake[robots]').
#
# Sizes and gains (see the README, "Other robots"):
# - human.stiffness 300 N/m per axis: the hand stiffness people show while
#   holding a posture is a few hundred N/m (Mussa-Ivaldi, Hogan & Bizzi 1985,
#   J. Neurosci. 5(10):2732-2743: ellipses of roughly 200-800 N/m);
# - the impedance model (7) Kp = 600 N/m, Kv = 120 N s/m (time constant 0.2 s):
#   within what the Panda's Cartesian impedance runs (franka_ros' example
#   defaults to 200 N/m, libfranka's to 150 N/m, both allow up to several
#   thousand);
# - one circle in Td = 10 s, as the paper's.
iterations: 20
divergence_max_error: 1.0
ilc:
  law: impedance-inverse
periods:
  schedule: table1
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
