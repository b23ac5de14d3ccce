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
  seed: 2381919379833281395
  joint_position_rad: 4.7068121322661885e-06
  joint_velocity_rad_s: 0.0008693082481197351
  base_position_m: 0.0
  base_attitude_rad: 3.297554708090447e-05
  base_linear_velocity_m_s: 0.0
  base_angular_velocity_rad_s: 9.094836468371125e-05
  ee_position_m: 0.0
  ee_attitude_rad: 0.0
  contact_force_n: 0.0
  gyro_bias_rad_s:
  - 8.4559761383327e-05
  - 1.7015940177552726e-05
  - 9.31094851450438e-05
  gyro_bias_drift_rad_s_sqrt_s: 2.6045953681004676e-06
  encoder_resolution_rad: 1.2e-05
perturbation:
  payload_mass: 1.0
  payload_inertia: 1.0
  link_mass: {}
  bodies:
    base_link:
      mass: 0.9422418351993622
      inertia: 0.9202258041711985
      com_offset_m:
      - 0.0006352322671790606
      - -0.0010001297946758293
      - -0.009558129135048016
    left_link_1:
      mass: 0.9543444354332871
      inertia: 0.9660087711232406
      com_offset_m:
      - -0.001167775922874493
      - -0.00685082599493071
      - 0.003493181243518946
    left_link_2:
      mass: 0.9111853472317242
      inertia: 1.0228549958582822
      com_offset_m:
      - -0.0050363645097439794
      - -3.474407570965914e-06
      - -0.006478337009587596
    left_link_3:
      mass: 0.9339964138523623
      inertia: 1.0105192362137747
      com_offset_m:
      - -0.005581940702952819
      - 0.0019425609694776367
      - 0.001801777455004593
    left_link_4:
      mass: 0.9730904067147723
      inertia: 1.050298729253126
      com_offset_m:
      - -0.0018294695810467147
      - -0.005469861511852156
      - 0.0012610263372363464
    left_link_5:
      mass: 1.0138960465497957
      inertia: 1.1935735457093197
      com_offset_m:
      - 0.0039454608273930426
      - 0.0008984764154779804
      - -0.010469906530805076
    left_link_6:
      mass: 0.9219839634272332
      inertia: 1.0317938202160917
      com_offset_m:
      - 0.00022791394903250197
      - 0.0067752005035437305
      - 0.0032257659625153676
    left_link_7:
      mass: 0.9223019915661986
      inertia: 1.0388619086150044
      com_offset_m:
      - 0.0024359827648546446
      - -0.0009820085370608246
      - -0.0017069286966172753
    right_link_1:
      mass: 0.9833903160134784
      inertia: 1.0182662296506346
      com_offset_m:
      - -0.001957802166582423
      - 0.0038061076707128438
      - -0.0019886919621281097
    right_link_2:
      mass: 1.0742606925154865
      inertia: 1.0801870213294875
      com_offset_m:
      - 0.004583172521590474
      - -0.01041294829970357
      - 0.0009375433598481424
    right_link_3:
      mass: 0.9360898562049983
      inertia: 0.8535059291063172
      com_offset_m:
      - 0.0046263254708947404
      - 0.0033598802122619996
      - -0.006383402047082991
    right_link_4:
      mass: 0.9737475498507683
      inertia: 0.9185937456750677
      com_offset_m:
      - -0.004377558045772649
      - 0.0013611506428626644
      - -0.001696914478993621
    right_link_5:
      mass: 1.0317924145005386
      inertia: 1.134281862679955
      com_offset_m:
      - -0.005139270435563757
      - -0.001725957682157955
      - -0.011655286785494566
    right_link_6:
      mass: 0.9945067958814943
      inertia: 1.1400118704574536
      com_offset_m:
      - -0.004392669399328661
      - -0.003979348810078563
      - 0.0051738279778539035
    right_link_7:
      mass: 0.9982128513360792
      inertia: 1.058404995658707
      com_offset_m:
      - -0.00395793631767208
      - -0.0009810869486398808
      - -0.009941302174076704
    payload:
      mass: 1.0118397413848086
      inertia: 0.9917015627705591
      com_offset_m:
      - -0.003743789588605726
      - -0.006716187667180298
      - -0.011353550135988549
faults:
- kind: joint_free
  target: left_joint_7
  from_s: 0.6750688246822218
  scale: 1.0
command_delay_samples: 0
