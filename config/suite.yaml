# ROS 2 params file of the node suite (pnmpc start --params-file). Settings that live in the
# component YAMLs (config/robot.yaml, plant.yaml, controller.yaml) are not repeated here: the
# nodes load those files (parameters robot_config, plant_config, controller_config).
/**:
  ros__parameters:
    use_sim_time: true        # node clocks follow /clock, published by plant_simulator
    mode: lockstep            # lockstep (deterministic) | realtime
plant_simulator:
  ros__parameters:
    duration_s: 0.0           # stop stepping at this simulation time (0: never)
    on_bad_command: hold      # hold the last valid command | safe (zero torque)
pnmpc_controller:
  ros__parameters:
    variant: pnmpc            # pnmpc | pnmpc1 | nmpc | passivity (read-only)
    horizon: 10               # read-only
    weights.position: 1.0     # changeable while running (ros2 param set)
    weights.velocity: 10.0
    weights.input: 1.0e-4
reference_generator:
  ros__parameters:
    lookahead: 11             # points per reference message: horizon + 1
