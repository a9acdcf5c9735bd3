# The sortie's envelope in slope and speed (docs/sortie.md, "On a slope"): the whole
# sample-return sortie on a slope of 0 to 30 deg in steps of 5 deg, the slope's downhill
# direction every 45 deg around the rover with time-optimal timing (10 % torque margin) and
# every 90 deg with the report's LSPB timing (a sortie of LSPB takes four times as long to
# simulate); the controller and the planner take gravity from the rover's IMU, the
# controller does not know the sample. 12 x 7 = 84 runs; the time-optimal cases come first,
# so a sweep stopped early has every slope and heading of them.
#   kapvik sweep docs/sweeps/envelope.yaml --out output/sweeps/envelope --workers 2
#   kapvik sweep --report output/sweeps/envelope     # envelope.md, envelope_polar.png, energy_time.png
name: envelope
scenarios: [sample_return]
dimensions:
  cases:
    - {timing: time_optimal, margin: 0.1, heading: 0.0}
    - {timing: time_optimal, margin: 0.1, heading: 45.0}
    - {timing: time_optimal, margin: 0.1, heading: 90.0}
    - {timing: time_optimal, margin: 0.1, heading: 135.0}
    - {timing: time_optimal, margin: 0.1, heading: 180.0}
    - {timing: time_optimal, margin: 0.1, heading: 225.0}
    - {timing: time_optimal, margin: 0.1, heading: 270.0}
    - {timing: time_optimal, margin: 0.1, heading: 315.0}
    - {timing: lspb, heading: 0.0}
    - {timing: lspb, heading: 90.0}
    - {timing: lspb, heading: 180.0}
    - {timing: lspb, heading: 270.0}
  slope: [0.0, 5.0, 10.0, 15.0, 20.0, 25.0, 30.0]
