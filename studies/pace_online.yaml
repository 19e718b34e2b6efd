# The pace basis under a warp with the phase estimated: online while the
# trial runs (the learner plays at the estimate and its rate), the phase
# method's fitted map after it (what it learns with). Simulation I, one
# signal against the rate basis, warp sizes 0.3 and 0.6, 10 seeds each,
# 60 iterations.
# Run it with: scilc sweep studies/pace_online.yaml [--out DIR]
simulation: sim1
scenario: paper_sim1
set: {iterations: 60, variation: warp, period_knowledge: online, method: phase}
axes:
  pace_basis: [none, rate]
  warp_size: [0.3, 0.6]
  seed: {range: [0, 10]}
