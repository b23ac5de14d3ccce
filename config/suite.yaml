# ROS 2 params file of the node suite (pnmpc start --params-file). Settings that live in the
# component YAMLs (config/robot.yaml, plant.yaml, controller.yaml) are not repeated here: the
# nodes load those files (parameters robot_config, plant_config, controller_config).
/**:
  ros__parameters:
    use_sim_time: true        # node clocks follow /clock, published by plant_simulator
    mode: lockstep            # lockstep (deterministic) | realtime
    realtime_priority: 0      # realtime mode: SCHED_FIFO priority 1-99 (0: normal scheduler)
plant_simulator:
  ros__parameters:
    duration_s: 0.0           # stop stepping at this simulation time (0: never)
    on_bad_command: hold      # hold the last valid command | safe (zero torque)
    realtime_priority: 80     # the loop's two ends run ahead of the other nodes
    clock_every: 10           # /clock every 10th sample (and the first and the last)
pnmpc_controller:
  ros__parameters:
    variant: pnmpc            # pnmpc | pnmpc1 | nmpc | passivity (read-only)
    horizon: 10               # read-only
    realtime_priority: 70
    split_realtime_priority: 0  # split mode (--servo): off the servo's critical path, on the normal scheduler
    weights.position: 1.0     # changeable while running (ros2 param set)
    weights.velocity: 10.0
    weights.input: 1.0e-4
    # gains.omega, gains.zeta, gains.null_space_damping: from controller_config, changeable while running
process_model:
  ros__parameters:
    realtime_priority: 60     # below the controller: at 500 Hz its work would delay the step (75 measured worse)
    split_realtime_priority: 0
reference_generator:
  ros__parameters:
    realtime_priority: 50     # a window every 20 ms, cheap, and the controller cannot run without one
    split_realtime_priority: 0
    window_every: 10          # samples between two reference windows
    lookahead: 31             # points per window: two blocks and a horizon (>= window_every + horizon + 1)
