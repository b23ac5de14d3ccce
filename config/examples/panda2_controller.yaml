# Worked example (docs/robots.md): the PNMPC controller of config/controller.yaml, unchanged but for
# the reference: the left Panda's end effector follows a waypoint spline from its initial pose
# (world frame; offsets from the initial position, rotations applied to the initial orientation).
variant: pnmpc              # pnmpc | pnmpc1 | nmpc | passivity
sample_time_s: 0.002        # 500 Hz
horizon: 10                 # Np: 20 ms ahead
blocking: [1, 3, 6]         # input blocks over the horizon (sum = horizon)
deadline_s: 0.002           # a solve past it falls back to F_s; 0 disables the check
limit_nodes: block_starts   # actuator limits at the first node of each block (all: at every node)
gains:                      # the terminal law F_s: R = omega^2 Lambda0, K_d = 2 zeta omega Lambda0
  omega: 20.0
  zeta: 1.0
  null_space_damping: 20.0  # tau_0 = -k_N M nu
weights:                    # K = blockdiag(position R, velocity Lambda0), W = input Lambda0^-1
  position: 1.0
  velocity: 10.0            # a damped transient: see docs/results.md, "Tuning"
  input: 1.0e-4
passivity:                  # eq 15 on the first move: w^T z <= -rho z^T z - nu_p w^T w
  rho: 0.0
  nu_p: 0.0
  cuts: 4                   # supporting-plane cuts when nu_p > 0
bias:
  enabled: true
  filter_time_constant_s: 0.01
solver:
  backend: daqp             # daqp (exact, dense active set) | osqp
  eps_abs: 1.0e-6
  eps_rel: 1.0e-6
  max_iter: 4000
  polish: false             # OSQP prints to stdout when polishing finds nothing to do
  check_termination: 5
reference:
  kind: spline
  arm: left
  spline:
    orientation: slerp
    waypoints:
      - {time_s: 1.0, offset_m: [0.04, 0.03, 0.0]}
      - {time_s: 2.0, offset_m: [0.08, -0.01, 0.03], rotation_rpy_rad: [0.0, 0.0, 0.2]}
      - {time_s: 3.0, offset_m: [0.03, -0.04, 0.01], rotation_rpy_rad: [0.0, 0.0, 0.1]}
      - {time_s: 4.0, offset_m: [0.0, 0.0, 0.0]}
