# The paper's runs (scilc reproduce): Simulation I, seed 0, the existing
# method (zero-fill, Li, Xu & Huang) against the proposed one (stretch) under
# both variations; Simulation II, Table I's periods, the speed variation, the
# paper's law (eq27) and the recommended one (impedance-inverse), each with
# stretch and zero-fill. Each run also goes to a folder of its name
# (summary.json, trajectories.npz); report.md fills templates/reproduce.md.
# Run it with: scilc reproduce [--out results] (or smaller: --iterations 3,
# --only simulation=sim1, --only method=stretch)
part_axis: simulation
keep_trajectories: true
parts:
  sim1:
    simulation: sim1
    set: {iterations: 60, seed: 0}
    axes:
      variation: [speed, truncation]
      method: [zero-fill, stretch]
    run: "sim1_{method}_{variation}"
    cost: 1
  sim2:
    simulation: sim2
    set: {iterations: 30, variation: speed}
    axes:
      law: [impedance-inverse, eq27]
      method: [stretch, zero-fill]
    run: "sim2_{law}_{method}"
    cost: 5
metrics: [iterations, first_max_error, iterations_to_5pct, stays_below_5pct_from,
          converged_from, final_max_error, tail_ratio, first_max_force,
          force_iterations_to_5pct, final_max_force]
summary: [bound_24, C_B, constraint_rate]
report:
  template: reproduce.md
  file: report.md
  number_format: .4g
  tables:
    sim1:
      rows: {simulation: sim1}
      columns:
        - [run, run | code]
        - [iterations, iterations]
        - ["max_error, iteration 1", first_max_error]
        - [first iteration <= 5 %, iterations_to_5pct]
        - [final max_error, final_max_error]
        - [median of last 10 / iteration 1, tail_ratio]
        - [bound (24), bound_24]
    sim2:
      rows: {simulation: sim2}
      columns:
        - [run, run | code]
        - [iterations, iterations]
        - ["max_error, iteration 1", first_max_error]
        - [first iteration <= 5 %, iterations_to_5pct]
        - ["max_force (N), iteration 1", first_max_force]
        - [first iteration force <= 5 %, force_iterations_to_5pct]
        - [final max_error (m), final_max_error]
        - [final max_force (N), final_max_force]
        - [bound (24), bound_24]
files:
  fig3_sim1.png:
    {draw: fig3_sim1, compare: [sim1_zero-fill_speed, sim1_stretch_speed], variation: speed}
  fig3_sim1_truncation.png:
    draw: fig3_sim1
    compare: [sim1_zero-fill_truncation, sim1_stretch_truncation]
    variation: truncation
  fig4_sim2_tracking.png:
    draw: fig4_sim2_tracking
    panels: &sim2_panels
      recommended law (impedance-inverse), stretch: sim2_impedance-inverse_stretch
      eq. (27) as printed, stretch: sim2_eq27_stretch
  fig5_sim2_force.png: {draw: fig5_sim2_force, panels: *sim2_panels}
  convergence.png: {draw: convergence, left: {simulation: sim1}, right: {simulation: sim2}}
  table1_periods.md: {draw: period_table}
  summaries.json: {draw: summaries}
