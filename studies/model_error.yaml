# Robustness to model error: norm-optimal ILC (m = 0, beta = 1)
# with its model's gain off by -50 % .. +100 % (model_law.model_gain_factor
# 0.5 .. 2; 1 is the scenario's own model), for three input-change weights w,
# on Simulation II (the paper's arm, the impedance model of eq. 13) and the
# Panda, under Table I's periods and under N(10 s, 0.5 s) periods (seed 0);
# 10 iterations each. The closed form on the model's top direction: each
# trial scales the error by 1 - 1 / (f (1 + w)), which stays inside the unit
# circle for f > 1 / (2 (1 + w)): a heavier weight saves a model whose gain is
# too low. Run it with: scilc sweep studies/model_error.yaml [--out DIR]
part_axis: robot
shared:
  law: &law {iterations: 10, law: norm-optimal, ilc.memory_m: 0, ilc.learning_rates: [1.0]}
  axes: &axes
    model_law.model_gain_factor: [0.4, 0.5, 0.8, 1.0, 1.2, 1.5, 2.0]
    model_law.input_change_weight: [0.01, 0.1, 1.0]
    periods.schedule: [table1, gaussian]
parts:
  paper arm:
    simulation: sim2
    scenario: paper_sim2
    set: *law
    axes: *axes
  panda:
    simulation: sim2
    scenario: panda_circle
    set: *law
    axes: *axes
