# Worked example (docs/robots.md): the truth plant of config/plant.yaml without the contact.
timestep_s: 0.0005          # the controller samples every 2 ms (4 plant steps)
integrator: RK4             # conserves momentum and energy to ~1e-12 over 10 s at this step
contact:                    # the one contact there can be is declared here: off, nothing touches the box
  enabled: false
  arm: left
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
