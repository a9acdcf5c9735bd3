# The sortie's envelope in slope and speed (docs/sortie.md, "On a slope"): the whole
# sample-return sortie on a slope of 0 to 30 deg in steps of 2.5 deg, downhill every 45 deg
# around the rover, with the report's LSPB timing and time-optimal timing at two torque
# margins; the controller and the planner take gravity from the rover's IMU, the
# controller does not know the sample. 13 x 8 x 3 = 312 runs; the timings come first, so a
# sweep stopped early has every slope and heading of the first.
#   kapvik sweep docs/sweeps/envelope.yaml --out output/sweeps/envelope
#   kapvik sweep --report output/sweeps/envelope     # envelope.md, envelope_polar.png, energy_time.png
name: envelope
scenarios: [sample_return]
dimensions:
  cases:
    - {timing: time_optimal, margin: 0.1}
    - {timing: time_optimal, margin: 0.3}
    - {timing: lspb}
  slope: [0.0, 2.5, 5.0, 7.5, 10.0, 12.5, 15.0, 17.5, 20.0, 22.5, 25.0, 27.5, 30.0]
  heading: [0.0, 45.0, 90.0, 135.0, 180.0, 225.0, 270.0, 315.0]
