# Simulation II on a Universal Robots UR5 (example-robot-data's URDF): a person
# guides the tool flange through a figure-eight in front of the robot, in 3-D.
# Run it with: scilc sim2 --scenario scenarios/ur5_figure_eight.yaml
# (needs the optional extra: pip install 'scilc-drake[robots]').
# Gains and human stiffness as in panda_circle.yaml (see its comments).
iterations: 20
divergence_max_error: 1.0
ilc:
  law: impedance-inverse
periods:
  schedule: table1
human:
  stiffness: [300.0, 300.0, 300.0]
  # the human's figure-eight (one in Td = 10 s) in a vertical plane facing the
  # robot, 24 cm wide and 12 cm high, through A
  path: !LissajousTrajectory
    center_m: [0.49, 0.11, 0.43]
    amplitudes_m: [0.12, 0.06]
    angular_rates: [0.6283185307179586, 1.2566370614359172]
    phases_rad: [0.0, 0.0]
    first_axis: [0.0, 1.0, 0.0]
    second_axis: [0.0, 0.0, 1.0]
robot:
  model: package://example-robot-data/robots/ur_description/urdf/ur5_robot.urdf
  base_frame: base_link
  end_effector_frame: tool0
  # a posture with the elbow up and the wrist down (rad)
  start_joint_guess: [0.0, -1.57, 1.57, -1.57, -1.57, 0.0]
controller:
  stiffness: [600.0, 600.0, 600.0]
  damping: [120.0, 120.0, 120.0]
task:
  space: xyz
  start_point_m: [0.49, 0.11, 0.43]
  # X_r(1): a smaller figure-eight through the same point
  first_reference: !LissajousTrajectory
    center_m: [0.49, 0.11, 0.43]
    amplitudes_m: [0.08, 0.03]
    angular_rates: [0.6283185307179586, 1.2566370614359172]
    phases_rad: [0.0, 0.0]
    first_axis: [0.0, 1.0, 0.0]
    second_axis: [0.0, 0.0, 1.0]
visualization:
  force_arrow_m_per_n: 0.01
