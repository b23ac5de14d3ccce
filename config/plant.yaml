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
noise:                      # standard deviations; all off by default
  seed: 0
  joint_position_rad: 0.0
  joint_velocity_rad_s: 0.0
  base_position_m: 0.0
  base_attitude_rad: 0.0
  base_linear_velocity_m_s: 0.0
  base_angular_velocity_rad_s: 0.0
  ee_position_m: 0.0
  ee_attitude_rad: 0.0
  contact_force_n: 0.0
perturbation:               # scale factors of the plant against the nominal model
  payload_mass: 1.0
  payload_inertia: 1.0
  link_mass: {}
