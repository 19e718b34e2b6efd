# The pace basis (ilc.pace_basis) against the paper's single signal in
# Simulation I: the paper's scenario (N(10 s, 0.5 s) periods, the speed
# variation), 60 iterations, 100 seeds each.
# Run it with: scilc sweep studies/pace_basis.yaml [--out DIR]
simulation: sim1
scenario: paper_sim1
set: {iterations: 60}
axes:
  pace_basis: [none, rate]
  seed: {range: [0, 100]}
