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
  seed: 4280472052209320086
  joint_position_rad: 6.9588256324647e-06
  joint_velocity_rad_s: 0.0008551390472979621
  base_position_m: 0.0
  base_attitude_rad: 1.6636120408000632e-05
  base_linear_velocity_m_s: 0.0
  base_angular_velocity_rad_s: 2.3215617742284735e-05
  ee_position_m: 0.0
  ee_attitude_rad: 0.0
  contact_force_n: 0.0
  gyro_bias_rad_s:
  - 0.0001877143636094099
  - -0.00014735883867008083
  - -1.875361954298811e-05
  gyro_bias_drift_rad_s_sqrt_s: 5.814950200245447e-06
  encoder_resolution_rad: 1.2e-05
perturbation:
  payload_mass: 1.0
  payload_inertia: 1.0
  link_mass: {}
  bodies:
    base_link:
      mass: 1.0061473405594916
      inertia: 0.955906978346604
      com_offset_m:
      - -0.0014733151439071796
      - -0.004741916726335836
      - -0.002868466054487226
    left_link_1:
      mass: 1.0200268108456252
      inertia: 0.89603204869068
      com_offset_m:
      - 0.010446647606206654
      - -0.0010266035782162545
      - -0.0006510683420573334
    left_link_2:
      mass: 1.0056036544854312
      inertia: 1.038147287911434
      com_offset_m:
      - 0.0031767948712857546
      - -0.0011394091997504435
      - -0.0026816054558209913
    left_link_3:
      mass: 0.9853367138447436
      inertia: 0.8190929690047096
      com_offset_m:
      - 0.0032496317371468785
      - 0.0049307955056435175
      - 0.0029697404892285503
    left_link_4:
      mass: 0.9427711152884048
      inertia: 0.92902921558683
      com_offset_m:
      - 0.004856826946068821
      - -0.0035821862605980932
      - -0.01070502602022599
    left_link_5:
      mass: 1.0859828510837617
      inertia: 1.1370688439857426
      com_offset_m:
      - 0.003232704936091451
      - 0.004884846425026796
      - -0.004513623298218358
    left_link_6:
      mass: 0.9707792694282911
      inertia: 0.9454115814470854
      com_offset_m:
      - 0.00467925502932661
      - -0.004800033579350726
      - -0.00792160807141201
    left_link_7:
      mass: 0.8544214054066079
      inertia: 0.9183425771748803
      com_offset_m:
      - -0.0005670933569102444
      - -0.006810866562719529
      - -0.004768664632186385
    right_link_1:
      mass: 1.0623860095166897
      inertia: 1.0522929342142782
      com_offset_m:
      - 0.006967941798889249
      - -0.003736720101633451
      - 0.0001877247841797388
    right_link_2:
      mass: 0.9493369090332303
      inertia: 1.0326067104682948
      com_offset_m:
      - 0.0019244394279914656
      - 0.011921781465191473
      - -0.003882145893342175
    right_link_3:
      mass: 1.0114519309848566
      inertia: 1.1033567576629386
      com_offset_m:
      - -0.00588526581804573
      - -0.00242598895148766
      - 0.00184038968239709
    right_link_4:
      mass: 1.0470077700054716
      inertia: 0.8755038518822474
      com_offset_m:
      - -0.004256697008662512
      - -0.005004626985644697
      - -0.0026154576208960766
    right_link_5:
      mass: 0.9751772728510825
      inertia: 1.0601141206144515
      com_offset_m:
      - -0.0038014378881617785
      - 0.0012647928024227023
      - -0.004816624508822953
    right_link_6:
      mass: 1.172255605852076
      inertia: 0.9574070712094899
      com_offset_m:
      - 0.00170044763172999
      - -0.001637147018661857
      - 0.002590941812711548
    right_link_7:
      mass: 0.8952599703756224
      inertia: 0.7460227759229942
      com_offset_m:
      - 0.004567578504500438
      - 0.0018379264299794788
      - -0.006128571875224125
    payload:
      mass: 1.0027116262279632
      inertia: 1.0862258684126198
      com_offset_m:
      - -0.0014456667285523003
      - -0.00638659588691174
      - 0.0021099979528524373
faults:
- kind: joint_free
  target: left_joint_7
  from_s: 1.0472221536664956
  scale: 1.0
command_delay_samples: 0
