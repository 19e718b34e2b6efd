# The model-based laws against the project's recommended law (the targets
# they were built to meet): Simulation II on the paper's arm and on the
# Panda, under Table I's periods and under N(10 s, 0.5 s) periods (10 seeds); Simulation I
# under the paper's N(10 s, 0.5 s) periods (10 seeds) with Drake's
# linearisation along the task. The model-based laws run with m = 0, beta =
# 1 (norm-optimal ILC's own update); the recommended laws with the
# scenario's m = 4 and betas. Run it with: scilc sweep studies/model_laws.yaml
part_axis: case
metrics: [iterations_to_5pct, stays_below_5pct_from, force_iterations_to_5pct,
          tail_ratio, final_max_error]
shared:
  sim2_laws: &sim2_laws
    impedance-inverse (m = 4): {law: impedance-inverse}
    norm-optimal: {law: norm-optimal, ilc.memory_m: 0, ilc.learning_rates: [1.0]}
    gradient: {law: gradient, ilc.memory_m: 0, ilc.learning_rates: [1.0]}
    inverse: {law: inverse, ilc.memory_m: 0, ilc.learning_rates: [1.0]}
parts:
  paper arm, Table I:
    simulation: sim2
    scenario: paper_sim2
    set: {iterations: 20}
    axes: {law_choice: *sim2_laws}
  paper arm, N(10, 0.5):
    simulation: sim2
    scenario: paper_sim2
    set: {iterations: 20, periods.schedule: gaussian}
    axes: {law_choice: *sim2_laws, seed: {range: [0, 10]}}
  panda, Table I:
    simulation: sim2
    scenario: panda_circle
    set: {iterations: 20}
    axes: {law_choice: *sim2_laws}
  panda, N(10, 0.5):
    simulation: sim2
    scenario: panda_circle
    set: {iterations: 20, periods.schedule: gaussian}
    axes: {law_choice: *sim2_laws, seed: {range: [0, 10]}}
  sim1:
    simulation: sim1
    scenario: paper_sim1
    set: {iterations: 30}
    axes:
      law_choice:
        d-type (m = 4): {law: d-type}
        norm-optimal w 0.01: {law: norm-optimal, ilc.memory_m: 0, ilc.learning_rates: [1.0]}
        norm-optimal w 1e-4:
          {law: norm-optimal, ilc.memory_m: 0, ilc.learning_rates: [1.0],
           model_law.input_change_weight: 0.0001}
        inverse: {law: inverse, ilc.memory_m: 0, ilc.learning_rates: [1.0]}
      seed: {range: [0, 10]}
