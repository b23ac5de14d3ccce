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
  seed: 1276072231593902649
  joint_position_rad: 7.226758969690388e-06
  joint_velocity_rad_s: 2.6600950893247544e-05
  base_position_m: 0.0
  base_attitude_rad: 4.917459794323709e-05
  base_linear_velocity_m_s: 0.0
  base_angular_velocity_rad_s: 1.1830682582329855e-05
  ee_position_m: 0.0
  ee_attitude_rad: 0.0
  contact_force_n: 0.0
  gyro_bias_rad_s:
  - 1.9810560494881385e-05
  - -0.00019979387664012532
  - 0.00016989428787024627
  gyro_bias_drift_rad_s_sqrt_s: 8.324203115649154e-07
  encoder_resolution_rad: 1.2e-05
perturbation:
  payload_mass: 1.0
  payload_inertia: 1.0
  link_mass: {}
  bodies:
    base_link:
      mass: 0.9779405903208238
      inertia: 1.1449452537073892
      com_offset_m:
      - -0.0023322870755557853
      - -0.004158959915189466
      - 0.0008764041123557612
    left_link_1:
      mass: 1.0455459279739685
      inertia: 0.9729921399081441
      com_offset_m:
      - 0.008470970207684322
      - 0.003140005878315346
      - 0.00011440816332593617
    left_link_2:
      mass: 0.9338310061312348
      inertia: 0.9038835433815365
      com_offset_m:
      - 0.004909937762471308
      - -0.014468367734149558
      - 0.003176285270988881
    left_link_3:
      mass: 1.0029358240525414
      inertia: 0.9982682299746505
      com_offset_m:
      - -0.0022120245029831876
      - -0.003763244187181465
      - -0.003947152645659056
    left_link_4:
      mass: 1.1050367540306933
      inertia: 1.097825593865829
      com_offset_m:
      - -0.001057648629606339
      - 0.007564989346559135
      - 0.0026493741723617233
    left_link_5:
      mass: 0.936757257481741
      inertia: 0.8851513521882343
      com_offset_m:
      - 0.00164931408669744
      - 0.004030141240147404
      - -0.012837985266724906
    left_link_6:
      mass: 0.9215747363971241
      inertia: 1.0860586699589654
      com_offset_m:
      - 0.007091992939967317
      - 0.0044908949662634595
      - 0.002239932654559383
    left_link_7:
      mass: 0.9922886378133341
      inertia: 0.9679099505765694
      com_offset_m:
      - -0.0032603560135489778
      - 0.007098849932124909
      - -0.0010895548632925225
    right_link_1:
      mass: 1.0484981433175635
      inertia: 1.0851160702417968
      com_offset_m:
      - -0.0016941680456868636
      - -0.0006758216493158879
      - -0.0015976709002970893
    right_link_2:
      mass: 0.9444399069322408
      inertia: 0.9374131594087658
      com_offset_m:
      - -0.006613295515576614
      - 0.0005454312641457136
      - -0.0007600481406914693
    right_link_3:
      mass: 0.9568734712738787
      inertia: 0.9759974570242327
      com_offset_m:
      - 0.0027828061284313967
      - -0.003454343915372689
      - -0.0016877662133946733
    right_link_4:
      mass: 0.9431400823615398
      inertia: 1.0468541137040057
      com_offset_m:
      - -0.007598335151861097
      - 0.004649596717284473
      - 0.0029155012300670496
    right_link_5:
      mass: 0.9861091860288703
      inertia: 0.7745511604561869
      com_offset_m:
      - -0.0007173196220972356
      - -0.0029179861250840655
      - 0.003027356443102543
    right_link_6:
      mass: 1.0428888825164218
      inertia: 0.9956795131752509
      com_offset_m:
      - -0.002902088555333964
      - -0.0033523190406018056
      - -0.0007300052707516926
    right_link_7:
      mass: 1.098406957183141
      inertia: 0.8634613022352249
      com_offset_m:
      - -0.0051993824505354716
      - 0.00438949645418314
      - 0.0013854125795874075
    payload:
      mass: 1.0506371808194517
      inertia: 1.0556065922872369
      com_offset_m:
      - 0.004809449715309427
      - 0.004885930556404568
      - 0.002520583046555443
faults:
- kind: joint_free
  target: left_joint_4
  from_s: 0.6801898421318465
  scale: 1.0
command_delay_samples: 1
