# The paper's Simulation 1 scenario: every field, as 'scilc show-scenario sim1' prints it.
# Run it with: scilc sim1 --scenario scenarios/paper_sim1.yaml
method: stretch
variation: speed
iterations: 60
seed: 0
desired_period_s: 10.0
period_mean_s: 10.0
period_std_s: 0.5
periods_s: []
memory_m: 4
grid_step_s: 0.01
sample_period_s: 0.0
integrator_accuracy: 1.0e-05
max_step_s: 0.1
divergence_max_error: 1000.0
learning_rates: [0.2, 0.18, 0.16, 0.14, 0.12]
sin_coefficient: 0.5
cos_coefficient: 0.8
input_gain: 12.0
output_gain: 0.05
initial_state: 0.0
