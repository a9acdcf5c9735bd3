# The estimator's tuning table (docs/control.md sec. 2.1) on the full graph: each
# (acceleration_noise, disturbance_drift) row over 8 encoder seeds x 5 plants (nominal and
# masses / friction at +-10 %) x the three report scenarios = 120 runs a row, 600 in all.
# The seeds come first, so a sweep stopped early has every row for its first seeds.
#   kapvik sweep docs/sweeps/tuning.yaml --out output/sweeps/tuning
#   kapvik sweep --report output/sweeps/tuning \
#       --by controller_node.acceleration_noise,controller_node.disturbance_drift
# ("no d", drift ~0, is left out: its hunting joints never settle, each such run would
# take the whole --timeout.)
name: tuning
scenarios: all
dimensions:
  seed: [1, 2, 3, 4, 5, 6, 7, 8]
  node_parameters:
    - {controller_node: {acceleration_noise: 1.0e-3, disturbance_drift: 1.0e-4}}
    - {controller_node: {acceleration_noise: 1.0e-3, disturbance_drift: 3.0e-4}}
    - {controller_node: {acceleration_noise: 2.0e-3, disturbance_drift: 6.0e-4}}
    - {controller_node: {acceleration_noise: 3.0e-3, disturbance_drift: 1.0e-3}}
    - {controller_node: {acceleration_noise: 1.0e-2, disturbance_drift: 3.0e-3}}
  cases:
    - {mass_scale: 1.0, friction_scale: 1.0}
    - {mass_scale: 1.1, friction_scale: 1.1}
    - {mass_scale: 0.9, friction_scale: 0.9}
    - {mass_scale: 1.1, friction_scale: 0.9}
    - {mass_scale: 0.9, friction_scale: 1.1}
