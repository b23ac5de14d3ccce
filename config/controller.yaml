# The PNMPC controller (pnmpc_core.controller). Tuning and its reasons: docs/results.md.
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
  kind: eq23                # eq23 | hold | step | circle | line | spline (docs/robots.md)
  arm: left
  eq23: {x0: 0.4, y0: 0.25, z0: 0.5, wn: 2.0, wp: 12.0, phi0: 1.6, a: 0.02}
  step_offset_m: [0.0, -0.05, 0.0]
  step_time_s: 0.5
