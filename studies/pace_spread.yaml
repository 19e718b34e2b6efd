# The pace basis against the spread of the trial lengths (Simulation I,
# speed variation): the periods' standard deviation 0.25 s to 2 s, one
# signal against the rate basis, 20 seeds each, 60 iterations.
# Run it with: scilc sweep studies/pace_spread.yaml [--out DIR]
simulation: sim1
scenario: paper_sim1
set: {iterations: 60, variation: speed}
axes:
  pace_basis: [none, rate]
  period_std_s: [0.25, 0.5, 1.0, 2.0]
  seed: {range: [0, 20]}
