# The paper's Simulation 2 scenario: every field, as 'scilc show-scenario sim2' prints it.
# Run it with: scilc sim2 --scenario scenarios/paper_sim2.yaml
method: stretch
variation: speed
iterations: 30
seed: 0
desired_period_s: 10.0
period_mean_s: 10.0
period_std_s: 0.5
periods_s: []
memory_m: 4
grid_step_s: 0.01
sample_period_s: 0.0
integrator_accuracy: 0.001
max_step_s: 0.1
divergence_max_error: 10.0
law: impedance-inverse
periods: table1
learning_rates: [0.25, 0.2, 0.18, 0.16, 0.14]
human_stiffness: [0.12, 0.14]
impedance_stiffness: [20.0, 30.0]
impedance_damping: [6.8, 7.5]
constraint_rate: 100.0
holding_rate: 10.0
constraint_settle_s: 0.1
human_path:
  center_m: [0.4, 0.0]
  semi_axes_m: [0.2, 0.2]
  angular_rate: 0.6283185307179586
first_reference:
  center_m: [0.5, 0.0]
  semi_axes_m: [0.1, 0.12]
  angular_rate: 0.6283185307179586
start_point_m: [0.6, 0.0]
start_joint_guess: [1.4, -2.8]
urdf_path: ''
end_effector_frame: end_effector
