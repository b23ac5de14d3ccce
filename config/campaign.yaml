# pnmpc campaign config/campaign.yaml --out DIR: Monte-Carlo over model error, sensor noise and
# bias, actuator faults and command delay, every controller on the same sampled plants (docs/robustness.md).
# Plant i's draws come from the stream (seed, i) alone; each row of DIR/runs holds them all.
runs: 1000                  # sampled plants; each is run by every controller
controllers: [pnmpc, pnmpc1, nmpc, passivity]
duration_s: 3.0             # the paper's transient settles within ~0.5 s; faults start at 0.5-1.5 s;
                            # the RMS is taken over t >= 2 s, as pnmpc simulate takes it
seed: 0
deadline_s: 0.0             # no solver deadline: a run does not depend on the machine's load
configs: {}                 # base robot/plant/controller configs (default: the shipped ones)
success:                    # settled to 1 mm, RMS below 0.5 mm, no divergence, finite, no limit exceeded
  settled_m: 1.0e-3
  rms_below_m: 5.0e-4
  steady_from_s: 2.0
  max_joint_rate_rad_s: 20.0  # robot.yaml has no rate limits; the nominal PNMPC run peaks at 11.4
model_error:                # every body with mass (base, 14 links, payload), drawn independently
  mass: {kind: normal, mean: 1.0, sigma: 0.05}        # factor on its mass
  inertia: {kind: normal, mean: 1.0, sigma: 0.10}     # factor on its inertia
  com_offset_m: {kind: normal, mean: 0.0, sigma: 0.005}  # centre of mass shift, each axis
sensors:                    # standard deviations per sample (500 Hz) unless said
  star_tracker_rad: {kind: uniform, low: 0.0, high: 5.0e-5}       # up to ~10 arcsec
  gyro_noise_rad_s: {kind: uniform, low: 0.0, high: 1.0e-4}
  gyro_bias_rad_s: {kind: normal, mean: 0.0, sigma: 1.0e-4}       # each axis, ~20 deg/h
  gyro_bias_drift_rad_s_sqrt_s: {kind: uniform, low: 0.0, high: 1.0e-5}
  encoder_noise_rad: {kind: uniform, low: 0.0, high: 1.0e-5}
  encoder_resolution_rad: {kind: fixed, value: 1.2e-5}            # 19-bit encoders
  joint_rate_noise_rad_s: {kind: uniform, low: 0.0, high: 1.0e-3}
faults:                     # one actuator fault on half the plants
  probability: 0.5
  kinds: [joint_free, joint_locked, joint_scaled, base_axis_lost, saturation]
  joints: [left_joint_1, left_joint_2, left_joint_3, left_joint_4, left_joint_5, left_joint_6, left_joint_7]
  from_s: {kind: uniform, low: 0.5, high: 1.5}
  torque_scale: {kind: uniform, low: 0.3, high: 1.2}    # joint_scaled
  saturation_scale: {kind: uniform, low: 0.5, high: 0.9}  # every actuator's limit, times this
command_delay_samples: [0, 1, 2]  # drawn uniformly
initial:
  random_velocity: true     # a seeded random start velocity (pnmpc simulate --initial-velocity-seed)
  offset_m: {kind: normal, mean: 0.0, sigma: 0.01}  # eq 23's centre moved, each axis
