# Generated from config/kapvik.yaml by `make moveit`. Do not edit by hand: edit the YAML and run `make moveit` again; tests/test_moveit_config.py fails when this copy is stale.
# From kapvik.yaml (the URDF has the same speed limits; MoveIt takes the joint ranges from the URDF):
#   max_velocity = motor.max_speed_rpm / gear_ratio, the motor at full speed;
#   max_acceleration = motor.rated_torque / (motor.rotor_inertia x gear_ratio), the motor-limited
#   acceleration: all of the torque on the rotor, none left for gravity and the links. Hence the
#   default acceleration scaling: planning.default_acceleration_scale, what the planner uses.
default_velocity_scaling_factor: 1.0
default_acceleration_scaling_factor: 0.005
joint_limits:
  azimuth_joint:
    has_velocity_limits: true
    max_velocity: 0.12840636639672565   # rad/s: 10300 rpm at the motor / gear ratio 8400
    has_acceleration_limits: true
    max_acceleration: 0.7167658730158731   # rad/s^2: 0.00867 N m / (1.44e-06 kg m^2 x 8400)
  shoulder_joint:
    has_velocity_limits: true
    max_velocity: 0.12840636639672565   # rad/s: 10300 rpm at the motor / gear ratio 8400
    has_acceleration_limits: true
    max_acceleration: 0.7167658730158731   # rad/s^2: 0.00867 N m / (1.44e-06 kg m^2 x 8400)
  elbow_joint:
    has_velocity_limits: true
    max_velocity: 0.20351197693065953   # rad/s: 10300 rpm at the motor / gear ratio 5300
    has_acceleration_limits: true
    max_acceleration: 1.1360062893081762   # rad/s^2: 0.00867 N m / (1.44e-06 kg m^2 x 5300)
  wrist_joint:
    has_velocity_limits: true
    max_velocity: 0.16098708622873067   # rad/s: 10300 rpm at the motor / gear ratio 6700
    has_acceleration_limits: true
    max_acceleration: 0.89863184079602   # rad/s^2: 0.00867 N m / (1.44e-06 kg m^2 x 6700)
