# Kapvik arm: the single source of truth for the robot model.
#
# Every package (kinematics, dynamics, planner, controller, encoder, URDF) reads this file
# through kapvik_description.model.load_description(); nothing else hard-codes a number of
# the robot. Angles are in degrees here (the human edge, as the report gives them); the
# loader converts them to radians. Everything else is SI.
#
# Each record carries a `source` naming where its numbers come from:
#   report   Corsetti & Lucchesi, "Kapvik Manipulator", January 2024 (shared/seed/...)
#   course   the course data set shared by two independent student implementations
#   brief    shared/design/KAPVIK.md, which resolves the report's slips
#   assumed  a value the sources leave out, with the reason
schema_version: 1

robot:
  name: kapvik_arm
  base_frame: arm_base        # frame 0 of the MDH chain, on the rover deck: z up, x forward
  tool_frame: tool0

gravity:
  acceleration: 3.71          # m/s^2, along -z of arm_base
  source: "Mars surface gravity; the course code's 3.37 is a digit swap (brief sec. 3). Use 9.81 for lab runs."

motor:                        # the same motor/gear assembly drives all four joints
  rated_torque: 8.67e-3       # N m
  rated_current: 0.84         # A
  rotor_inertia: 1.44e-6      # kg m^2
  max_speed_rpm: 10300.0      # rpm
  efficiency: 1.0             # gearbox efficiency, scales the joint torque limit
  source: "tau_m: report sec. 7.3; current, rotor inertia, speed: course data; efficiency 1 assumed (brief sec. 3)"

# One record per joint, base to tip. The MDH row follows report eq. 2:
#   T(i-1, i) = Rx(alpha) Dx(a) Rz(theta) Dz(d),  theta = q + offset.
# `child_link` is the body the joint moves. `tube` is that link's structural tube; it runs
# along the link's x axis from this joint to the next one, so its length is the next
# joint's `a` (no second copy of the length). The actuator of joint i+1 sits at the distal
# end of link i (on the next joint's axis); the azimuth actuator sits on the deck.
joints:
  - name: azimuth_joint
    child_link: azimuth_link
    mdh: {alpha_deg: 0.0, a: 0.0, d: 0.0, offset_deg: 0.0}
    limits_deg: {lower: -160.0, upper: 100.0}
    actuator_mass: 1.15       # kg
    gear_ratio: 8400.0
    coulomb_friction: {positive: 1.5e-4, negative: -5.0e-4}   # N m at the motor, qd > 0 / qd < 0
    source: "MDH: report Table 1; limits: report Table 2; mass, gear ratio, friction: course data"

  - name: shoulder_joint
    child_link: upper_arm_link
    mdh: {alpha_deg: 90.0, a: 0.0, d: 0.0, offset_deg: 90.0}
    limits_deg: {lower: -90.0, upper: 90.0}
    actuator_mass: 1.28
    gear_ratio: 8400.0
    coulomb_friction: {positive: 1.5e-4, negative: -5.0e-4}
    tube: {outer_radius: 0.020, inner_radius: 0.018, density: 3500.0}   # m, m, kg/m^3
    source: "MDH: report Table 1 and its q_off = 90 deg; limits: report Table 2; tube: report sec. 2 (40 mm x 2 mm), density: course data; mass, gear ratio, friction: course data"

  - name: elbow_joint
    child_link: forearm_link
    mdh: {alpha_deg: 0.0, a: 0.44, d: 0.0, offset_deg: 180.0}
    limits_deg: {lower: -150.0, upper: 110.0}
    actuator_mass: 1.39
    gear_ratio: 5300.0
    coulomb_friction: {positive: 1.5e-4, negative: -5.0e-4}
    tube: {outer_radius: 0.020, inner_radius: 0.018, density: 3500.0}
    source: "a = upper arm 0.44 m and offset 180 deg as in the report's code; its sec. 2 text swaps the lengths and omits the 180 deg, which misses its own targets by 3.6 cm (brief sec. 2); limits: report Table 2; mass, gear ratio, friction: course data"

  - name: wrist_joint
    child_link: scoop_link
    mdh: {alpha_deg: 0.0, a: 0.46, d: 0.0, offset_deg: 0.0}
    limits_deg: {lower: -90.0, upper: 5.0}
    actuator_mass: 0.67
    gear_ratio: 6700.0
    coulomb_friction: {positive: 1.5e-4, negative: -5.0e-4}
    source: "a = forearm 0.46 m as in the report's code (brief sec. 2); limits: report Table 2; mass, gear ratio, friction: course data"

# Alternative arm lengths, selectable by name (RobotDescription.with_arm_lengths).
arm_length_variants:
  report_code: {upper_arm: 0.44, forearm: 0.46}
  report_text: {upper_arm: 0.46, forearm: 0.44}
  source: "report sec. 2 text (0.46 / 0.44) vs the report's MATLAB code (0.44 / 0.46); only report_code reproduces the report's configurations"

tool:
  mass: 0.5                   # kg, scoop and camera as a point mass
  offset: [0.0, 0.0, 0.0]     # m, tool point in the wrist frame (frame 4)
  source: "mass assumed 0.5 kg (brief sec. 3: the report gives none); offset 0: the report's tool point is the origin of frame 4"

# Named configurations: defined by their joint values (deg, report q convention). The
# Cartesian target is the report's, kept as a check of the kinematics (m, tool point).
configurations:
  - name: stowage
    description: "arm folded flat on the deck for transport"
    positions_deg: [0.0, 90.0, 0.0, 0.0]
    source: "report sec. 6.1.1"
  - name: navigation
    description: "mast locked against the deck as a closed triangle, steady support for the navigation camera"
    positions_deg: [0.0, 40.37, -83.58, 0.0]
    cartesian_target: [-0.6, 0.0, 0.0]
    source: "report Figure 4 and sec. 6.1.1 (Figure 4's caption rounds q2 to 40)"
  - name: sample_retrieval
    description: "scoop on the ground in front of the rover, 0.31 m below the arm base"
    positions_deg: [0.0, -74.81, 97.22, 0.0]
    cartesian_target: [0.6, 0.0, -0.31]
    source: "report Figure 5"
  - name: sample_transfer
    description: "scoop above the sample container on the deck"
    positions_deg: [75.96, -24.76, 54.47, 0.0]
    cartesian_target: [0.1, 0.4, 0.0]
    source: "report Figure 6 (captioned 'Navigation' and x_sto by mistake)"
  - name: scoop
    description: "sample_retrieval with the wrist turned: the scoop's opening (+y of the wrist frame) faces the terrain, 23 deg below horizontal; turning back to sample_retrieval lifts the sample"
    positions_deg: [0.0, -74.81, 97.22, -45.0]
    source: "assumed (the report gives no scoop angle, brief sec. 8): wrist -45 deg, half of its [-90, 5] deg range, turns the opening from 22 deg above to 23 deg below horizontal, enough to bite into loose soil; the tool point (the wrist axis) stays on the ground"
  - name: dump
    description: "sample_transfer with the wrist turned fully: the scoop's opening faces down into the container"
    positions_deg: [75.96, -24.76, 54.47, -90.0]
    source: "assumed (the report gives no dump angle, brief sec. 8): the wrist's lower limit -90 deg turns the opening to 60 deg below horizontal, past the angle of repose of loose sand (about 30-40 deg), so the sample slides out"

# Routes between named configurations through joint via points (deg). The first via point
# is the start configuration and the last the goal; each segment takes its time in
# `segment_times` (s). Accelerations are the motor-limited maxima tau_m / (Jm G) times
# `acceleration_scale`. The planner uses the route of an ordered pair when there is one;
# the reverse of a route is its via points and times reversed.
# Scenarios are the report's motions, each one route; report 5a is the first, 5b the
# other two in a row.
scenarios:
  - name: stowage_to_navigation
    start: stowage
    goal: navigation
    via_points_deg:
      - [0.0, 90.0, 0.0, 0.0]
      - [0.0, 0.0, 0.0, 0.0]
      - [0.0, 0.0, -83.58, 0.0]
      - [0.0, 40.37, -83.58, 0.0]
    segment_times: [45.0, 35.0, 30.0]
    acceleration_scale: 5.0e-3
    source: "report sec. 6.1.1 and 7.3 (task 5a, simulated in task 6)"
  - name: stowage_to_sample_retrieval
    start: stowage
    goal: sample_retrieval
    via_points_deg:
      - [0.0, 90.0, 0.0, 0.0]
      - [0.0, 0.0, 0.0, 0.0]
      - [0.0, 0.0, 0.0, 0.0]
      - [0.0, -74.81, 97.22, 0.0]
    segment_times: [45.0, 1.0, 45.0]
    acceleration_scale: 5.0e-3
    source: "report sec. 6.1.2 and 7.4 (task 5b, first leg)"
  - name: sample_retrieval_to_sample_transfer
    start: sample_retrieval
    goal: sample_transfer
    via_points_deg:
      - [0.0, -74.81, 97.22, 0.0]
      - [0.0, -24.76, 54.47, 0.0]
      - [0.0, -24.76, 54.47, 0.0]
      - [75.96, -24.76, 54.47, 0.0]
    segment_times: [30.0, 1.0, 40.0]
    acceleration_scale: 6.0e-3
    source: "report sec. 6.1.3 and 7.5 (task 5b, second leg); its first q2 via point -70.2 is a slip for the start pose -74.81 (brief sec. 2)"

# Described routes that are not report scenarios (the sortie's wrist legs): the same
# fields; robot.route() finds them after the scenarios.
routes:
  - name: sample_retrieval_to_scoop
    start: sample_retrieval
    goal: scoop
    via_points_deg:
      - [0.0, -74.81, 97.22, 0.0]
      - [0.0, -74.81, 97.22, -45.0]
    segment_times: [35.0]
    acceleration_scale: 5.0e-3
    source: "assumed: the wrist alone, in place (the default route would fold the arm up to the transit pose and back); 35 s = 1.25 x the eq. 18 minimum 26.4 s at the default acceleration scale, rounded up"
  - name: sample_transfer_to_dump
    start: sample_transfer
    goal: dump
    via_points_deg:
      - [75.96, -24.76, 54.47, 0.0]
      - [75.96, -24.76, 54.47, -90.0]
    segment_times: [47.0]
    acceleration_scale: 5.0e-3
    source: "assumed: the wrist alone, over the container; 47 s = 1.25 x the eq. 18 minimum 37.4 s at the default acceleration scale, rounded up"
  - name: sample_transfer_to_stowage
    start: sample_transfer
    goal: stowage
    via_points_deg:
      - [75.96, -24.76, 54.47, 0.0]
      - [75.96, 0.0, 54.47, 0.0]
      - [75.96, 0.0, 0.0, 0.0]
      - [0.0, 0.0, 0.0, 0.0]
      - [0.0, 90.0, 0.0, 0.0]
    segment_times: [28.0, 33.0, 49.0, 53.0]
    acceleration_scale: 5.0e-3
    source: "assumed: the sortie's stowing leg, the fold-turn-unfold route (planning.transit_configuration) with its default times (1.25 x the eq. 18 minimum, rounded up), written out so that the sortie keeps it; a motion between other poses is planned (kapvik_planner.path_planning)"

# Missions: a start configuration and legs run one after another, each on the route of
# its (start, goal) pair (a described scenario or its reverse, else the planner's default
# route). `payload` on a leg: attach the sample when the leg ends, or release it.
missions:
  - name: sample_return
    description: "the sortie of report sec. 6.1.3: scoop a sample at sample_retrieval, carry it to the container, tip it out, stow the arm"
    start: stowage
    legs:
      - {goal: sample_retrieval}
      - {goal: scoop, payload: attach}
      - {goal: sample_retrieval}
      - {goal: sample_transfer}
      - {goal: dump, payload: release}
      - {goal: sample_transfer}
      - {goal: stowage}
    source: "sequence: report sec. 6.1.3 and brief sec. 8 (scoop at sample_retrieval, tool locked while carried, tipped out at the container); the scoop and dump legs and the stowing leg assumed"

# The sample the scoop carries (brief sec. 8). mass = bulk_density x scoop_volume x
# fill_fraction; centre of mass and inertia in the wrist frame (frame 4, the tool frame).
payload:
  name: regolith_sample
  bulk_density: 1300.0        # kg/m^3
  scoop_volume: 1.340e-4      # m^3
  fill_fraction: 0.8
  center_of_mass: [0.0, -0.015, 0.0]              # m, in the tool frame
  inertia_diagonal: [5.8e-5, 8.9e-5, 5.8e-5]      # kg m^2, about the centre of mass, tool axes
  source: "bulk density: Martian near-surface soil, ~1300-1500 kg/m^3 (Morgan et al., A Pre-Landing Assessment of Regolith Properties at the InSight Landing Site, Space Science Reviews 214:104, 2018, sec. on density); the low end for the loose top layer a scoop takes (NOT Mars' mean density 3,934 kg/m^3, which a student implementation used with a full 5 cm sphere for 2.06 kg). scoop_volume: a hemispherical bowl of radius 0.04 m (2/3 pi r^3 = 1.340e-4 m^3; the bowl the URDF and kapvik animate draw, the brief's 5 cm scale). fill_fraction assumed: a scoop dragged through loose sand comes up mostly full, 0.8 leaves the heap off. centre of mass: the centroid of a solid hemisphere, 3 r / 8 = 0.015 m from the opening towards the bowl's bottom (-y of the wrist frame; the opening faces +y). inertia: that hemisphere of the sample's mass 0.139 kg, 83/320 m r^2 across its axis and 2/5 m r^2 about it (y); negligible beside G^2 Jm, kept for the payload's correctness"

# Clearance of the arm against the scene (kapvik_planner.clearance).
clearance:
  scoop_radius: 0.04          # m, the scoop as a ball about the tool point
  sample_spacing: 0.005       # m, points checked along each link's tube
  scoop_on_ground: [sample_retrieval, scoop]   # on legs from or to these the scoop may touch the ground
  source: "scoop radius: the bowl of the URDF visual and kapvik animate (0.04 m), holding the forearm tube's last 0.04 m; spacing assumed: an eighth of a tube diameter, so that the tube surface between two checked points sags by under 0.2 mm; scoop on the ground: sample_retrieval's tool point is on the terrain (report Figure 5), scoop turns the wrist there; no link may touch the ground on any leg, nor the scoop on the others"

# Defaults of the planner, used where no route is given for a pair.
planning:
  default_acceleration_scale: 5.0e-3
  transit_configuration_deg: [null, 0.0, 0.0, null]   # null: keep the joint where it is
  segment_time_margin: 1.25   # default routes: times = margin x the eq. 18 minimum, rounded up to 1 s
  manipulability_warning: 0.01   # m^3, |det J_reduced| below this along a plan is warned about
  source: "transit pose q2 = q3 = 0: the via point of the report's routes 5a and 5b (arm upright and folded, clear of the deck); margin assumed; manipulability warning assumed: about 5 % of the best |det J_reduced| = L1 L2 (L1 + L2) = 0.18 m^3 (sample_retrieval 0.12, sample_transfer 0.068; stowage and the transit pose, folded, are singular: 0)"

control:
  rate: 100.0                 # Hz
  kp: 100.0                   # 1/s^2
  kv: 20.0                    # 1/s, 2 sqrt(kp): critically damped
  source: "report sec. 7.3"

encoder:
  position_noise_stddev_deg: 0.025
  source: "report sec. 7.2: magnetic encoder, sigma = 0.025 deg per reading"

plant:
  rate: 1000.0                # Hz, integration step of the simulated arm
  source: "assumed: 10 steps per control period"

# The rover's inertial measurement unit, at rest on the deck: the plant publishes its readings
# (/rover/imu), and the controller and the planner level the arm's gravity from them. Each
# sample's white noise is the density times sqrt(rate / 2) (the band up to the output rate's
# Nyquist frequency); each bias is one constant draw per run of this standard deviation, per axis.
imu:
  frame: base_link            # the rover's base frame (REP 105); its axes are arm_base's
  accelerometer_noise_density: 2.256e-4   # m/s^2/sqrt(Hz): 23 ug/sqrt(Hz) x 9.80665 m/s^2
  accelerometer_bias: 1.275e-4            # m/s^2: 13 ug
  gyro_noise_density_deg: 0.008           # deg/s/sqrt(Hz)
  gyro_bias_deg: 2.222e-3                 # deg/s: 8 deg/h
  source: "Analog Devices ADIS16470 (an industrial MEMS IMU, the class a small rover carries), data sheet Rev. C: rate noise density 0.008 deg/s/sqrt(Hz) rms, in-run bias stability 8 deg/h (gyroscope) and 13 ug (accelerometer), accelerometer noise density 23 ug/sqrt(Hz) rms (f = 10 Hz to 40 Hz, no filtering); the in-run bias stability taken as the bias of a run (the factory calibration removes the turn-on bias); frame: the IMU at the rover's base frame, axes aligned with the arm base bolted to the deck (assumed)"

# The arm's surroundings, in arm_base (m; z up, x forward): what `kapvik animate` draws and
# what a planner's clearance check tests against (brief sec. 8). Boxes are axis-aligned.
scene:
  deck:                       # the rover's top plate, the arm base on it
    size: [0.85, 0.78]        # m, x by y of the top
    center: [-0.225, 0.0]     # m, x, y of the top's centre
    top: -0.09                # m, z of the top
    thickness: 0.05           # m
    source: "size: course code (0.85 m x 0.78 m deck); centre assumed so that the deck reaches the navigation pose's locked tip at x = -0.6 and ends at x = 0.2, clear of sample_retrieval's scoop at x = 0.6; top: 0.09 m below the arm base axis, as the second implementation (half its 0.18 m joint housings; the folded arm on a rest support, not modelled). Not 0.04 m (a link radius plus 0.02 m, the first choice): the report's routes 5a and 5b fold the arm with the wrist 0.02 m below the shoulder (transit pose q2 = q3 = 0) and sweep it down past the deck's front edge, and the scoop (a 0.04 m ball, clearance.scoop_radius) would dig into a deck that high; thickness assumed (drawing only)"
  ground:
    height: -0.31             # m, z of the terrain
    source: "course code: arm base 0.31 m above the ground, consistent with sample_retrieval's tool point at z = -0.31 (report Figure 5): the scoop rests on the ground"
  container:                  # the open sample container
    center: [0.1, 0.4]        # m, x, y of its opening's centre
    size: [0.1, 0.1, 0.07]    # m, x, y, depth
    rim: -0.09                # m, z of its open top
    source: "size: second implementation (0.1 x 0.1 x 0.07 m, rim flush with the deck top); centre: under sample_transfer's tool point [0.1, 0.4, 0] (report Figure 6), set into the deck's left edge; rim flush with the deck top, so the scoop's tool point at z = 0 is 0.09 m above its opening"
