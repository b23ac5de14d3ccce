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
  seed: 2299302237117872458
  joint_position_rad: 7.790060906101089e-06
  joint_velocity_rad_s: 0.0003930538244236397
  base_position_m: 0.0
  base_attitude_rad: 1.1107507216540302e-06
  base_linear_velocity_m_s: 0.0
  base_angular_velocity_rad_s: 1.9467094083421543e-05
  ee_position_m: 0.0
  ee_attitude_rad: 0.0
  contact_force_n: 0.0
  gyro_bias_rad_s:
  - 0.00027423996293535717
  - -0.0001086252983088458
  - -6.518694878282297e-05
  gyro_bias_drift_rad_s_sqrt_s: 1.1440183160485508e-06
  encoder_resolution_rad: 1.2e-05
perturbation:
  payload_mass: 1.0
  payload_inertia: 1.0
  link_mass: {}
  bodies:
    base_link:
      mass: 0.9974320113263739
      inertia: 1.0376170350922254
      com_offset_m:
      - 0.002909039438048587
      - 0.004859286444428396
      - -0.0037208292506833284
    left_link_1:
      mass: 1.0313247762703002
      inertia: 0.988126790875636
      com_offset_m:
      - -0.0033356341522121674
      - 0.002315541561803941
      - 0.0023698967145416856
    left_link_2:
      mass: 0.9360326145306037
      inertia: 0.8526313081041869
      com_offset_m:
      - -0.0012138658546391368
      - 0.0009815857102721687
      - 0.0009088022365473989
    left_link_3:
      mass: 1.0544548165868526
      inertia: 0.942314728699185
      com_offset_m:
      - -0.01172946182674873
      - -0.003877882993546526
      - -0.0008814059041232417
    left_link_4:
      mass: 0.9676766138800941
      inertia: 0.9611974012979567
      com_offset_m:
      - -0.002311317288791954
      - -0.005863731848409397
      - 0.006722122051202055
    left_link_5:
      mass: 0.9591214445238977
      inertia: 0.8349186319486017
      com_offset_m:
      - -0.001676242413474732
      - 0.001097749131641446
      - 0.003521548427465596
    left_link_6:
      mass: 0.9417441271522791
      inertia: 0.9356341966913322
      com_offset_m:
      - 0.0028819544038839917
      - -0.001506604663810668
      - 0.0001224224546748314
    left_link_7:
      mass: 0.9770295219881122
      inertia: 1.1023757544789974
      com_offset_m:
      - -0.0049232453668527085
      - -0.007526337461042514
      - -0.003612812634864447
    right_link_1:
      mass: 1.0179253727337054
      inertia: 0.899300166799801
      com_offset_m:
      - 0.0003369927558453201
      - -0.0008339008119522676
      - -0.004551482687826677
    right_link_2:
      mass: 0.9990498979756388
      inertia: 1.0145893150823448
      com_offset_m:
      - -0.006899093374818877
      - -0.003520781546437978
      - -0.0030787726676831536
    right_link_3:
      mass: 1.05978181832566
      inertia: 0.8374291380164686
      com_offset_m:
      - -0.007033449366835962
      - 0.00044538559810531866
      - -0.0070399242600697465
    right_link_4:
      mass: 0.9681597922450775
      inertia: 1.0257939374932834
      com_offset_m:
      - 0.002120217923334191
      - -0.008646990396742677
      - -0.00560279460676719
    right_link_5:
      mass: 0.9525872079618659
      inertia: 1.1545905204826656
      com_offset_m:
      - 0.01605671709439175
      - -0.0018057728714979283
      - -0.002657658168681243
    right_link_6:
      mass: 0.9344122485006806
      inertia: 0.8363958926160258
      com_offset_m:
      - -0.00250028561751776
      - -0.006236309410729658
      - 0.0034784181547648503
    right_link_7:
      mass: 1.034435741391557
      inertia: 0.9569454795394167
      com_offset_m:
      - 0.01118868007555936
      - -0.003140508905266605
      - 0.0008196629450102954
    payload:
      mass: 0.9461428912956776
      inertia: 0.953297459087157
      com_offset_m:
      - -0.0075133025334014674
      - 0.005933613047363693
      - 3.7313085814922564e-05
faults:
- kind: joint_free
  target: left_joint_2
  from_s: 1.0825043211387726
  scale: 1.0
command_delay_samples: 0
