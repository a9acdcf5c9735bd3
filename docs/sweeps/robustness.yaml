# Robustness of the closed loop (docs/control.md sec. 5): the plant's every per-joint factor
# (link mass, Coulomb friction of each sign, gearbox efficiency) and the tool mass and rotor
# inertia drawn uniformly within +-10 % of the description, a fresh encoder noise seed per
# run; 100 runs of each report scenario.
#   kapvik sweep docs/sweeps/robustness.yaml --out output/sweeps/robustness
#   kapvik sweep --report output/sweeps/robustness
name: robustness
scenarios: all
combine: random
runs: 100
draw_seed: 17
dimensions:
  seed: {low: 1, high: 100000}
  mismatch: {spread: 0.1}
