# Worked example (docs/robots.md): two Franka Emika Panda arms (7 DoF, from the example-robot-data
# package: pip install 'pnmpc[robots]') on the paper's spacecraft, the right one holding a 2 kg box.
#
# Each arm is the Panda URDF from its root panda_link0 to the tool-centre frame panda_hand_tcp;
# its links and joints are named left_panda_* and right_panda_*. The fingers (prismatic joints off
# that path) are locked at zero and keep their mass; the DAE visual meshes stay out of the MuJoCo
# plant (a warning says so); the dynamics are the URDF's <inertial>. Torque limits are the URDF's
# <limit effort> (87 N m on joints 1-4, 12 N m on 5-7). The initial angles are solved by inverse
# kinematics, from the given angles, for the end-effector poses below (spacecraft frame: the tool axis forward and 59 degrees down, the wrist away from its singularity).

spacecraft:                 # the paper's 40 kg chaser (Tables 1-2), as config/robot.yaml
  body:
    mass_kg: 40.0
    box_m: [0.5, 0.5, 0.3]
    inertia_g_m2: [1130.0, 1130.0, 1660.0]
  force_limit_n: 100.0
  torque_limit_nm: 50.0

arms:
  - name: left
    mount: {xyz_m: [0.0, 0.2, 0.15]}        # panda_link0 on the spacecraft's top face
    urdf:
      file: package://example-robot-data/robots/panda_description/urdf/panda.urdf
      ee_link: panda_hand_tcp
    initial_q_rad: [0.0, -0.3, 0.0, -2.2, 0.0, 1.9, 0.785]   # where the IK starts
    initial_ee_pose: {xyz_m: [0.35, 0.25, 0.75], rpy_rad: [0.0, 2.6, 0.0]}
  - name: right
    mount: {xyz_m: [0.0, -0.2, 0.15]}
    urdf:
      file: package://example-robot-data/robots/panda_description/urdf/panda.urdf
      ee_link: panda_hand_tcp
    initial_q_rad: [0.0, -0.3, 0.0, -2.2, 0.0, 1.9, 0.785]
    initial_ee_pose: {xyz_m: [0.35, -0.25, 0.75], rpy_rad: [0.0, 2.6, 0.0]}

payload:                    # a 2 kg, 0.2 m box in the right hand (within the Panda's 3 kg)
  attached_to: right_ee
  placement: {xyz_m: [0.0, 0.0, 0.1]}
  body:
    mass_kg: 2.0
    box_m: [0.2, 0.2, 0.2]
    inertia_g_m2: [13.333, 13.333, 13.333]
