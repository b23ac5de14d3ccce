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
  seed: 1068328026956755191
  joint_position_rad: 3.6890299006084986e-07
  joint_velocity_rad_s: 0.000679679204434547
  base_position_m: 0.0
  base_attitude_rad: 1.0045445567174684e-06
  base_linear_velocity_m_s: 0.0
  base_angular_velocity_rad_s: 5.4827477860285306e-05
  ee_position_m: 0.0
  ee_attitude_rad: 0.0
  contact_force_n: 0.0
  gyro_bias_rad_s:
  - -0.00012499783120124275
  - -0.0003139291642188983
  - 3.2290111931943e-05
  gyro_bias_drift_rad_s_sqrt_s: 8.824683618727104e-06
  encoder_resolution_rad: 1.2e-05
perturbation:
  payload_mass: 1.0
  payload_inertia: 1.0
  link_mass: {}
  bodies:
    base_link:
      mass: 0.9938786994043967
      inertia: 1.1246211701385114
      com_offset_m:
      - -0.0016529866829831591
      - -0.008290921143714752
      - -0.002267812529251057
    left_link_1:
      mass: 1.0387700510605191
      inertia: 0.7698694558704632
      com_offset_m:
      - 0.0009382482926146086
      - -0.003522125852546502
      - 0.005564568645016037
    left_link_2:
      mass: 1.0222779178643533
      inertia: 1.036844239183103
      com_offset_m:
      - -0.004937648199275483
      - -0.0016507730625289188
      - 0.0006072879238448179
    left_link_3:
      mass: 1.0103221266747617
      inertia: 0.8800603388322381
      com_offset_m:
      - -0.001497736095309036
      - -0.0029717960045982216
      - 0.009634380117954233
    left_link_4:
      mass: 0.893425778317918
      inertia: 1.0613799176180212
      com_offset_m:
      - -0.0020621916642190085
      - 0.005278461698058109
      - 0.0005134182641332822
    left_link_5:
      mass: 0.9923753239067625
      inertia: 1.0564566337469914
      com_offset_m:
      - -0.0027230760824424743
      - 0.0019740464428105974
      - -0.0005156082133834174
    left_link_6:
      mass: 0.9946457005546547
      inertia: 0.7942532111863461
      com_offset_m:
      - 0.003158142969948083
      - 0.005902405547274713
      - 0.004119467994920016
    left_link_7:
      mass: 0.9467328056802194
      inertia: 0.9580294343094143
      com_offset_m:
      - 0.0008008841391834681
      - 5.2011188319857965e-05
      - -0.0019839611438926957
    right_link_1:
      mass: 0.9726911987139648
      inertia: 0.8627632182924769
      com_offset_m:
      - 0.01089769305326185
      - -0.0033224404303601237
      - -0.0070125750805746095
    right_link_2:
      mass: 1.0556966974815225
      inertia: 0.9462815439491893
      com_offset_m:
      - -0.004048123477001652
      - 0.002873901436477739
      - 0.011734452199644032
    right_link_3:
      mass: 1.0354162482307976
      inertia: 1.084912108251539
      com_offset_m:
      - -0.0063985943880961104
      - 0.005277218225484176
      - 0.002381690203623394
    right_link_4:
      mass: 0.9514657395656718
      inertia: 1.148468676423483
      com_offset_m:
      - 0.0036450153981364476
      - -0.006349077088172973
      - 0.0011533850163846053
    right_link_5:
      mass: 0.9310982577165766
      inertia: 1.1196360110424537
      com_offset_m:
      - -0.003632204281898227
      - -0.0002654833301770262
      - 0.003669110304348109
    right_link_6:
      mass: 0.9799210901634894
      inertia: 0.9257738004555032
      com_offset_m:
      - 0.001622407537691955
      - -0.006717347598558616
      - -0.004254410085300383
    right_link_7:
      mass: 0.9817633837874319
      inertia: 1.0466722019402952
      com_offset_m:
      - -0.0005985242948789379
      - -0.010592146162323448
      - -0.002534066600833712
    payload:
      mass: 0.9477832827729007
      inertia: 0.9641221590681905
      com_offset_m:
      - -0.0017785222831050238
      - 0.002216782791359348
      - 0.006496579714373702
faults:
- kind: joint_free
  target: left_joint_6
  from_s: 0.8873117577143066
  scale: 1.0
command_delay_samples: 2
