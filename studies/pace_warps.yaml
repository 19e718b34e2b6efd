# The pace basis under a warp inside the trial (Simulation I), the phase
# known before the trial (period knowledge oracle-phase: the learner plays at
# the human's own warp s_i(t) and learns with it): one signal against the
# rate basis, warp sizes 0.3 and 0.6, 10 seeds each, 60 iterations.
# Run it with: scilc sweep studies/pace_warps.yaml [--out DIR]
simulation: sim1
scenario: paper_sim1
set: {iterations: 60, variation: warp, period_knowledge: oracle-phase}
axes:
  pace_basis: [none, rate]
  warp_size: [0.3, 0.6]
  seed: {range: [0, 10]}
