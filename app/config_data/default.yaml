# mgemu testbed description. Every key is validated by app/config.py; units are in the
# key names or comments. "(assumption)" marks values that are not from a read datasheet
# (see FACTS.md in the shared docs) — change them to your lab's measured values.

rig: sim                      # sim | hardware | fake-hardware

loop:
  rate_hz: 1000               # control loop [Hz]
  physics_substeps: 2         # MuJoCo steps per control cycle
  pacing: realtime            # realtime | free (as fast as possible)

arm:                          # Mitsubishi PA10-7C, standard DH, theta offsets 0
  dh_alpha_deg: [-90, 90, -90, 90, -90, 90, 0]
  dh_a_m: [0, 0, 0, 0, 0, 0, 0]
  dh_d_m: [0.315, 0, 0.45, 0, 0.5, 0, 0.08]
  base_height_m: 0.0
  joint_limits_deg: [177, 91, 174, 137, 255, 165, 255]     # +/- ; S2 is +/-94 on some units
  joint_velocity_limits_rad_s: [1.0, 1.0, 2.0, 2.0, 6.283, 6.283, 6.283]  # (check)
  link_masses_kg: [9.78, 8.41, 3.52, 4.31, 3.45, 1.46, 0.24]  # inertias are estimated
  base_mass_kg: 3.04
  payload_kg: 10.0            # rated payload (check)
  home_deg: [0, 30, 0, 60, 0, 90, 0]   # flange pointing straight down
  servo:
    bandwidth_hz: 25.0        # joint velocity-servo bandwidth (assumption)
    damping_ratio: 1.0        # (assumption)
    armature_kgm2: [2.0, 2.0, 1.0, 1.0, 0.3, 0.3, 0.1]   # reflected rotor inertia (assumption)
    velocity_time_constant_s: 0.003   # drive's first-order command lag before the PI loop [s]
                                      # (assumed: ~50 Hz; FACTS.md gives only the 2 ms cycle)
  encoders:                   # what the simulated servo interface reports
    enabled: true             # false: the plant's exact joint angles and velocities
    resolution_rad: 6.0e-6    # angle quantum (assumed: 2^20 counts/rev at the joint; typical
                              # 2^17-2^20 count/rev absolute encoders through a harmonic drive)
    velocity_filter_hz: 100.0 # low-pass on the differenced angles giving the velocity (assumed)
    velocity_noise_rad_s: 1.0e-4   # sigma of noise on the reported velocity (assumed)
    seed: 0                   # velocity-noise generator
  workspace:                  # allowed box for the flange, in W [m]
    min_m: [0.2, -0.6, 0.0]
    max_m: [1.1, 0.6, 1.3]
  ik:
    damping: 0.02             # damped least squares lambda
    position_gain_1_s: 20.0   # pulls the measured tip onto the virtual pose [1/s]
    velocity_lead_s: null     # lead of delay_compensation mode "lead" [s]; null: the loop delay
    servo_feedforward: false  # command the servo model's inverse (light virtual masses)
    limit_margin_deg: 5.0     # slow-down zone before each joint limit [deg]

sensor:                       # ATI Gamma SI-32-2.5 (all values: check)
  model: ATI Gamma SI-32-2.5
  range: [32, 32, 100, 2.5, 2.5, 2.5]                       # +/- [N, N m]
  resolution: [0.00625, 0.00625, 0.0125, 0.0005, 0.0005, 0.00025]   # [N, N m]
  noise_std: [0.00625, 0.00625, 0.0125, 0.0005, 0.0005, 0.00025]    # (assumption: 1 count)
  rate_hz: 1000
  delay_s: 0.001              # (assumption)
  mass_kg: 0.255
  diameter_m: 0.0754
  height_m: 0.0333
  seed: 0
  bias_S: [0.8, -0.5, 2.0, 0.02, -0.03, 0.01]   # simulated offset, removed by tare (assumption)
  accelerometer:              # at B, S's axes, sampled with each wrench (the ATI has none)
    enabled: false            # true (simulation only): B's acceleration in each sample
    noise_std_m_s2: 0.005     # per axis (assumption: low-noise MEMS, ~25 ug/sqrt(Hz), 500 Hz)
    resolution_m_s2: 0.001    # (assumption)
    range_m_s2: 78.5          # +/- per axis (assumption: 8 g)

robot:                        # ASTRO: mass and geometry are not published (assumption)
  name: ASTRO
  payload: astro              # astro | probe (rigid probe for the velocity test)
  body_mass_kg: 3.0           # (assumption)
  body_radius_m: 0.125        # (assumption)
  body_height_m: 0.06         # (assumption)
  mount_length_m: 0.03        # sensor tool face to body top (assumption)
  limbs:
    count: 6
    link_lengths_m: [0.04, 0.10, 0.13]     # hip yaw link, thigh, shank (assumption)
    link_masses_kg: [0.05, 0.12, 0.10]     # (assumption)
    link_radius_m: 0.012
    joint_stiffness_Nm_rad: [10.0, 6.0, 6.0]   # k of eq. (11) (assumption)
    joint_damping_Nms_rad: [0.06, 0.045, 0.045] # (assumption: reference e ~ 0.54, Fig. 8)
    posture_deg: [0, 20, 70]               # hip yaw, hip pitch down, knee down
    postures:                              # named postures [yaw, pitch, knee] deg (assumption)
      stance: [0, 20, 70]                  # the rest posture above
      crouch: [0, 0, 85]                   # wide and low
      reach: [0, 50, 35]                   # legs stretched down
      tuck: [0, 65, 80]                    # feet gathered under the body
    foot_radius_m: 0.015
    # each joint a position servo of stiffness/damping above, holding posture_deg at rest
    joint_limits_deg: [[-60, 60], [-45, 110], [-10, 150]]  # yaw, pitch, knee (assumption)
    max_velocity_rad_s: [6.0, 6.0, 6.0]    # servo speed limit per joint (assumption)
    max_torque_Nm: [5.0, 5.0, 5.0]         # servo torque limit per joint (assumption)
    gravity_compensation: true             # testbed: the servos hold the limbs' weight in 1 g
                                           # less the emulated gravity (joint angles + attitude)
  probe_mass_kg: 2.0
  probe_radius_m: 0.03

surface:                      # the landing table: a top on a spring-damper along its normal
  height_m: 0.0               # top at rest (its own weight compensated)
  center_m: [0.65, 0.0]
  size_m: [0.8, 0.8]
  tilt_deg: 0.0               # theta of eq. (23)-(28), about W's y axis
  friction: 0.6               # mu (assumption)
  stiffness_N_m: 20000.0      # K of the whole top [N/m] (assumption: a table with a rubber mat)
  damping_Ns_m: 216.0         # c [N s/m] of the top's suspension, the table's own (assumption):
                              # zeta = c / (2 sqrt(K M)) = 0.2 for the default M = 14.62 kg
  top_mass_kg: 0.3            # moving mass of the top (assumption)

controller:                   # eq. (1): m dv/dt = q - K dx - C v, per axis (x y z rx ry rz)
  m: [10.0, 10.0, 10.0, 0.5, 0.5, 0.5]   # [kg x3, kg m^2 x3]
  K: [0, 0, 0, 0, 0, 0]                   # [N/m x3, N m/rad x3]
  C: [0, 0, 0, 0, 0, 0]                   # [N s/m x3, N m s/rad x3]
  discretization: exact       # exact (zero-order hold) | explicit (the paper's eq. 3)
  gravity:
    preset: micro             # micro (1e-6 g) | itokawa | ryugu | bennu | eros | zero | custom
    custom_m_s2: 0.0
  compensation:
    tare_at_start: true
    payload_mass_kg: null     # null: from the robot model
    payload_com_S_m: null     # null: from the robot model
    inertial: false           # add the payload's inertial force back (measured arm acceleration)
    accel_window_cycles: 1    # its velocity difference over this many cycles
  command_latency_s: 0.001    # controller -> servo (assumption)
  ramp_time_s: 0.5            # live parameter changes ramp over this time
  delay_compensation:
    mode: lead                # off (none) | lead (arm lead) | predictor (contact-force
                              # prediction) | passivity (PO/PC)
    threshold_J: 0.0          # passivity: energy surplus tolerated before damping [J]
    delay_s: null             # passivity pairing delay; null: sensor.delay_s + command_latency_s
    window_cycles: 5          # predictor: samples in the contact-stiffness regression
  rotation: true

safety:
  force_limit_fraction: 0.9   # of the sensor range
  stale_cycles: 5
  max_lost_fraction: 0.01
  max_tip_speed_m_s: 1.0

hardware:
  netft:
    host: 192.168.1.1         # the Net F/T box (lab network)
    rdt_port: 49152
    http_port: 80
    counts_per_force: null    # null: read cfgcpf from netftapi2.xml
    counts_per_torque: null
    timeout_s: 0.5
  arm_bridge:
    host: 192.168.1.2
    command_port: 50010
    state_port: 50011
    timeout_s: 0.5
    ack_window: 10            # unacknowledged commands in flight before a fault
    max_lost_fraction: 0.05   # of the bridge's states lost or bad over the last second
  fake_arm_missed_cycles: 3   # --rig fake-hardware: the PA10 brakes after 3 missed 2 ms cycles

experiment:
  name: free_float
  description: The robot hangs still in emulated microgravity.
  duration_s: 5.0
  start_height_m: 0.3
  settle_s: 0.3
  launch_coast_s: 0.25        # a moving start holds its velocity this long after the 0.4 s
                              # ramp: the arm's tracking transient and the limbs' swing decay
  landing_velocity_m_s: 0.0
  initial_twist_W: [0, 0, 0, 0, 0, 0]
  pulse: null
  reference: true

console:
  host: 127.0.0.1
  port: 8080
  operator_token: null        # null: random token printed at start (MGEMU_TOKEN overrides)
  snapshot_hz: 60
  viewer_estop: true          # every client may press E-STOP (stopping is always safe)
  operator_grace_s: 2.0       # operator disconnected this long: the run pauses and holds
  allowed_origins: []         # browser origins besides the served host ("*": any)
  client_rate_hz: 50          # widget messages per second per client; the excess is dropped
  unlock_backoff_s: 1.0       # wait after a wrong token, doubling per failure

link:                         # operator console -> robot, and telemetry back (mgemu execute)
  preset: lab                 # lab (0 s) | leo (0.25 s) | asteroid (16 min light time, scaled) | custom
  asteroid_time_scale: 0.0020833333333333333  # 1/480: Itokawa's 960 s one way -> 2 s in the lab
  delay_s: 0.0                # custom: one-way delay [s]
  jitter_s: 0.0               # custom: extra delay per packet, uniform in [0, jitter_s] [s]
  loss: 0.0                   # custom: probability a packet is lost
  seed: 0                     # seed of the delay and loss draws
  telemetry_hz: 50            # telemetry packets per second back to the operator
