# The robot of Kalaycioglu & De Ruiter (2023): a 40 kg chaser spacecraft, two 7-DoF arms
# and a common payload. Masses and prism dimensions are the paper's Table 1; inertias are
# Table 2 (g m^2) about each body's centre of mass, in the body's own axes.
#
# The arm geometry (the paper's Fig. 2C is not in its text) is ours: see docs/arm-geometry.md.
# Joints 3-5 are parallel z axes, so they carry the planar task of eq 23 in the plane z = 0.35;
# the end effector sits 0.15 m above, at z = 0.5.
#
# Deviation (docs/paper-deviations.md, D1): Table 1 gives link 7 as a 1 x 0.1 x 0.1 m prism of
# 3 kg, whose I_yy = I_zz would be 252 g m^2, while Table 2 prints 1.7 g m^2 (a 1 kg, 0.1 m cube).
# We take link 7 as a 0.1 m cube of 3 kg: 5 g m^2 on every axis.
# Table 2's payload inertia (830 g m^2 on every axis) is not that of Table 1's 0.4 x 1 x 0.4 m,
# 10 kg prism (967, 267, 967 g m^2); we keep the paper's printed value (D2).

spacecraft:
  body:
    mass_kg: 40.0
    box_m: [0.5, 0.5, 0.3]
    inertia_g_m2: [1130.0, 1130.0, 1660.0]
  force_limit_n: 100.0      # per base axis
  torque_limit_nm: 50.0     # per base axis
  initial_position_m: [0.0, 0.0, 0.0]
  initial_euler132_rad: [0.0, 0.0, 0.0]

arms:
  - name: left
    mount: {xyz_m: [0.0, 0.2, 0.15]}      # on the spacecraft's top face
    ee_offset_m: [0.0, 0.0, 0.10]          # end-effector frame in link 7; its z axis is the approach axis
    initial_q_rad: [0.0, 0.0, 1.242887974916, -1.743344577324, 3.642049255998, 0.0, 0.0]   # ee at [0.6, 0.3, 0.5]
    joints: &seven_dof_arm
      - origin_m: [0.0, 0.0, 0.0]
        axis: [0, 0, 1]
        torque_limit_nm: 50.0
        link: {mass_kg: 1.0, box_m: [0.1, 0.1, 0.1], com_m: [0.0, 0.0, 0.05], inertia_g_m2: [1.7, 1.7, 1.7]}
      - origin_m: [0.0, 0.0, 0.10]
        axis: [0, 1, 0]
        torque_limit_nm: 50.0
        link: {mass_kg: 1.0, box_m: [0.1, 0.1, 0.1], com_m: [0.0, 0.0, 0.05], inertia_g_m2: [1.7, 1.7, 1.7]}
      - origin_m: [0.0, 0.0, 0.10]
        axis: [0, 0, 1]
        torque_limit_nm: 50.0
        link: {mass_kg: 3.0, box_m: [0.43, 0.1, 0.1], com_m: [0.215, 0.0, 0.0], inertia_g_m2: [5.0, 48.7, 48.7]}
      - origin_m: [0.43, 0.0, 0.0]
        axis: [0, 0, 1]
        torque_limit_nm: 50.0
        link: {mass_kg: 5.0, box_m: [0.64, 0.1, 0.1], com_m: [0.32, 0.0, 0.0], inertia_g_m2: [8.3, 174.8, 174.8]}
      - origin_m: [0.64, 0.0, 0.0]
        axis: [0, 0, 1]
        torque_limit_nm: 50.0
        link: {mass_kg: 3.0, box_m: [0.1, 0.1, 0.1], com_m: [0.05, 0.0, 0.0], inertia_g_m2: [5.0, 5.0, 5.0]}
      - origin_m: [0.10, 0.0, 0.0]
        axis: [0, 1, 0]
        torque_limit_nm: 50.0
        link: {mass_kg: 1.0, box_m: [0.1, 0.1, 0.1], com_m: [0.0, 0.0, 0.025], inertia_g_m2: [1.7, 1.7, 1.7]}
      - origin_m: [0.0, 0.0, 0.05]
        axis: [1, 0, 0]
        torque_limit_nm: 50.0
        link: {mass_kg: 3.0, box_m: [0.1, 0.1, 0.1], com_m: [0.0, 0.0, 0.05], inertia_g_m2: [5.0, 5.0, 5.0]}

  - name: right                            # the left arm mirrored in the x-z plane
    mount: {xyz_m: [0.0, -0.2, 0.15]}
    ee_offset_m: [0.0, 0.0, 0.10]
    initial_q_rad: [0.0, 0.0, -1.242887974916, 1.743344577324, -3.642049255998, 0.0, 0.0]  # ee at [0.6, -0.3, 0.5]
    joints: *seven_dof_arm

# Held by the right end effector; its lower face (z = 0.5 at the start) is the plane the
# left end effector slides on in the paper's scenario.
payload:
  attached_to: right_ee
  placement: {xyz_m: [0.15, -0.3, 0.2]}    # in right_ee, whose axes start rotated by pi about z
  body:
    mass_kg: 10.0
    box_m: [0.4, 1.0, 0.4]
    inertia_g_m2: [830.0, 830.0, 830.0]
