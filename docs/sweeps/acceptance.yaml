# The acceptance grid of docs/control.md sec. 5 on the full graph: 8 encoder seeds x the
# nominal plant and four uniform perturbations of masses and friction (+-10 %) x the three
# report scenarios = 120 runs.
#   kapvik sweep docs/sweeps/acceptance.yaml --out output/sweeps/acceptance
#   kapvik sweep --report output/sweeps/acceptance
name: acceptance
scenarios: all
dimensions:
  seed: [1, 2, 3, 4, 5, 6, 7, 8]
  cases:
    - {mass_scale: 1.0, friction_scale: 1.0}
    - {mass_scale: 1.1, friction_scale: 1.1}
    - {mass_scale: 0.9, friction_scale: 0.9}
    - {mass_scale: 1.1, friction_scale: 0.9}
    - {mass_scale: 0.9, friction_scale: 1.1}
