# written by pnmpc campaign: the plant of one run
timestep_s: 0.0005
integrator: RK4
contact:
  enabled: true
  arm: left
  sphere_radius_m: 0.01
  friction: 0.0
  timeconst_s: 0.004
  dampratio: 1.0
noise:
  seed: 1522228489760773646
  joint_position_rad: 2.9456151060480333e-06
  joint_velocity_rad_s: 0.0006416976850299978
  base_position_m: 0.0
  base_attitude_rad: 2.5985299503247506e-05
  base_linear_velocity_m_s: 0.0
  base_angular_velocity_rad_s: 5.897570851660692e-05
  ee_position_m: 0.0
  ee_attitude_rad: 0.0
  contact_force_n: 0.0
  gyro_bias_rad_s:
  - 9.519542182933073e-05
  - -1.653944550931126e-05
  - -4.231042979449406e-05
  gyro_bias_drift_rad_s_sqrt_s: 9.480495093934707e-06
  encoder_resolution_rad: 1.2e-05
perturbation:
  payload_mass: 1.0
  payload_inertia: 1.0
  link_mass: {}
  bodies:
    base_link:
      mass: 0.9034310894317231
      inertia: 0.9191367275240904
      com_offset_m:
      - 0.004648461945251856
      - -0.0023045227991372683
      - 0.015323099093961715
    left_link_1:
      mass: 1.0778351005261433
      inertia: 0.925064255301744
      com_offset_m:
      - 0.002409193415765464
      - -0.0009331224715585173
      - 0.0010533395361484437
    left_link_2:
      mass: 1.0309005327385647
      inertia: 1.0330537443680292
      com_offset_m:
      - -0.007663985211602239
      - -0.002535567451861217
      - -0.0013850721715122259
    left_link_3:
      mass: 1.0083861361123434
      inertia: 0.9461385401021095
      com_offset_m:
      - -0.0009195147519947103
      - 0.0013224494887574586
      - 0.002881570910252471
    left_link_4:
      mass: 1.0028318268993257
      inertia: 0.889118355346576
      com_offset_m:
      - -0.007844204434317333
      - -0.002186043727270585
      - 0.014382864704775082
    left_link_5:
      mass: 1.0698601733687494
      inertia: 0.9329457908001898
      com_offset_m:
      - 0.010409271121862056
      - 0.0035310841778405898
      - -0.0026484221945105193
    left_link_6:
      mass: 0.9512015488456594
      inertia: 1.0009159927908131
      com_offset_m:
      - 0.0013708385114075369
      - 0.0001905265547755173
      - 0.009145941888745788
    left_link_7:
      mass: 0.9786748876836842
      inertia: 0.9725927166906855
      com_offset_m:
      - -0.007264173100945198
      - -0.0026176302249414337
      - 0.004113955421232914
    right_link_1:
      mass: 1.028297409086727
      inertia: 0.9682858234379561
      com_offset_m:
      - -0.004818511585435316
      - -0.0018820154689672853
      - 0.006936778445149266
    right_link_2:
      mass: 1.0510225505292174
      inertia: 1.1496712508582552
      com_offset_m:
      - 0.0031302936934200143
      - 0.0013981646048359696
      - -0.0013663177845041016
    right_link_3:
      mass: 0.9634563808681724
      inertia: 1.152122177063426
      com_offset_m:
      - -0.001329427787303569
      - 0.0008714509655699822
      - -0.001343030789913115
    right_link_4:
      mass: 0.9680178725497298
      inertia: 1.0128209850724559
      com_offset_m:
      - -0.006763354325338942
      - 0.0014585428995648108
      - -0.00466123891135335
    right_link_5:
      mass: 0.8829079959063452
      inertia: 1.0527866370195342
      com_offset_m:
      - -0.00019577600943363821
      - -0.003921954584764513
      - -0.010290996766352686
    right_link_6:
      mass: 1.0681038603213293
      inertia: 1.1942548157124873
      com_offset_m:
      - 0.0006829163449943285
      - 0.0015327617852858503
      - -0.007888553006707048
    right_link_7:
      mass: 0.9951368208994352
      inertia: 1.0376857446663121
      com_offset_m:
      - -0.0006742657047431109
      - -0.007727389750087497
      - 0.00544336990764369
    payload:
      mass: 0.9570831119214834
      inertia: 0.9207055666496539
      com_offset_m:
      - -0.00023238285841451617
      - 0.0047315335729604755
      - -0.003407934577526065
faults:
- kind: joint_free
  target: left_joint_1
  from_s: 1.1808730284753235
  scale: 1.0
command_delay_samples: 2
