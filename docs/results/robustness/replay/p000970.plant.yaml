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
  seed: 2326051611936714698
  joint_position_rad: 1.9888549562428784e-06
  joint_velocity_rad_s: 0.00018741700546305175
  base_position_m: 0.0
  base_attitude_rad: 2.1205653247525908e-05
  base_linear_velocity_m_s: 0.0
  base_angular_velocity_rad_s: 8.932441649298103e-05
  ee_position_m: 0.0
  ee_attitude_rad: 0.0
  contact_force_n: 0.0
  gyro_bias_rad_s:
  - -0.00014431067435878556
  - -0.00014016880322038626
  - 0.00010547344469168008
  gyro_bias_drift_rad_s_sqrt_s: 3.1446560847338893e-06
  encoder_resolution_rad: 1.2e-05
perturbation:
  payload_mass: 1.0
  payload_inertia: 1.0
  link_mass: {}
  bodies:
    base_link:
      mass: 1.0023648418029598
      inertia: 1.1202677323700447
      com_offset_m:
      - 0.002529051392060192
      - -0.005314835891049491
      - 0.001578217816735385
    left_link_1:
      mass: 0.9936194513758245
      inertia: 1.0275377492956914
      com_offset_m:
      - -0.010350669824767334
      - -0.0049019314579913315
      - -0.007830127869269201
    left_link_2:
      mass: 1.025642372776106
      inertia: 1.1123992753652692
      com_offset_m:
      - 0.005352239661866485
      - -0.00655864236411474
      - 0.002430666343661977
    left_link_3:
      mass: 0.9832354193824107
      inertia: 0.9642687248093693
      com_offset_m:
      - -0.004822196780867298
      - -0.00712434097142925
      - -0.006731439192301834
    left_link_4:
      mass: 0.9993823111331169
      inertia: 0.9997553641523886
      com_offset_m:
      - 0.006958859511078339
      - 0.0039804102342767805
      - -0.004769496051620598
    left_link_5:
      mass: 0.9824900926334922
      inertia: 1.0259643232672868
      com_offset_m:
      - -0.0036808389672778824
      - 0.006190688158473726
      - 0.004969553047368406
    left_link_6:
      mass: 1.006269588473524
      inertia: 0.9243532316314188
      com_offset_m:
      - -0.005406944602962465
      - -0.0011238611186116542
      - 0.0009408531503128655
    left_link_7:
      mass: 0.9747788552891664
      inertia: 0.9885793043299648
      com_offset_m:
      - 0.008261206577131565
      - 0.003907802301659837
      - -0.007193548967505622
    right_link_1:
      mass: 0.9924800331183496
      inertia: 1.0066370643071465
      com_offset_m:
      - -0.003640759174653049
      - 0.0038594957409051303
      - 0.0033844576524845534
    right_link_2:
      mass: 1.0003777491455683
      inertia: 1.0449079476309509
      com_offset_m:
      - -0.008763395009902603
      - 0.00016123789453917386
      - 0.013109783395614638
    right_link_3:
      mass: 1.0856697291001431
      inertia: 1.140657985758517
      com_offset_m:
      - -0.009202527652445155
      - -0.00013801696138799892
      - 0.008698560496557834
    right_link_4:
      mass: 1.0197654376275855
      inertia: 0.8027438761264698
      com_offset_m:
      - -0.003589120910876237
      - 0.004471902085287832
      - 0.00036981542759602115
    right_link_5:
      mass: 0.9740320144607253
      inertia: 1.0538584338238048
      com_offset_m:
      - -0.0026116465327835504
      - -0.0037350263727695993
      - -0.001991739135541428
    right_link_6:
      mass: 0.9670218670663883
      inertia: 1.1799230611957872
      com_offset_m:
      - -0.001884454442355655
      - -0.009447575502366912
      - 0.005184211237631671
    right_link_7:
      mass: 0.9142863409443266
      inertia: 0.9275975058486569
      com_offset_m:
      - -0.0013163058291431793
      - 0.0010781577704311917
      - 0.0008595336756189908
    payload:
      mass: 1.0726616476584698
      inertia: 0.7502673152492189
      com_offset_m:
      - 0.0050353650941096974
      - -0.002799855994779098
      - 0.0030112359175992094
faults:
- kind: joint_free
  target: left_joint_6
  from_s: 1.2690002089624275
  scale: 1.0
command_delay_samples: 2
