# The truth plant (plant_sim): MuJoCo at a fixed step, in zero gravity.
timestep_s: 0.0005          # the controller samples every 2 ms (4 plant steps)
integrator: RK4             # conserves momentum and energy to ~1e-12 over 10 s at this step
contact:
  enabled: true
  arm: left                 # its end effector slides on the payload's lower face
  sphere_radius_m: 0.01
  friction: 0.0             # frictionless sliding
  timeconst_s: 0.004
  dampratio: 1.0
# Everything below makes the plant differ from what the controller and its process model
# believe (they are built from robot.yaml and never read this file); all of it is off here.
noise:                      # sensor noise (white, Gaussian: standard deviations) and bias
  seed: 0
  joint_position_rad: 0.0   # joint encoders
  joint_velocity_rad_s: 0.0 # joint rates
  base_position_m: 0.0
  base_attitude_rad: 0.0    # star tracker (a random rotation vector of this sigma per axis)
  base_linear_velocity_m_s: 0.0
  base_angular_velocity_rad_s: 0.0  # gyros, white noise
  ee_position_m: 0.0
  ee_attitude_rad: 0.0
  contact_force_n: 0.0
  gyro_bias_rad_s: [0.0, 0.0, 0.0]  # gyro bias at t = 0, base axes (each within +-1 rad/s)
  gyro_bias_drift_rad_s_sqrt_s: 0.0 # the bias's random walk, rad/s per sqrt(s)
  encoder_resolution_rad: 0.0       # encoders read in steps of this (after their noise); 0: continuous
perturbation:               # the plant's masses against the nominal model
  payload_mass: 1.0         # scale factors
  payload_inertia: 1.0
  link_mass: {}             # link name: factor on its mass and inertia together
  bodies: {}                # body name: {mass: factor, inertia: factor, com_offset_m: [x, y, z]}
                            # (centre of mass shifted in the body's frame); e.g.
                            # base_link: {mass: 1.05, inertia: 0.95, com_offset_m: [0.01, 0.0, -0.005]}
faults: []                  # actuator faults, each from its time on (s); kinds:
                            # - {kind: joint_free, target: left_joint_3, from_s: 1.0}    torque lost
                            # - {kind: joint_locked, target: left_joint_3, from_s: 1.0}  brake holds it
                            # - {kind: joint_scaled, target: left_joint_3, scale: 0.5}   torque x scale (0-2)
                            # - {kind: base_axis_lost, target: tx, from_s: 0.5}          fx fy fz tx ty tz
                            # - {kind: saturation, target: joints, scale: 0.8}           limits x scale (0-1],
                            #   target a joint, a base axis, joints, base or all; the controller keeps robot.yaml's
command_delay_samples: 0    # the actuators apply the command of this many control samples ago (zero before)
