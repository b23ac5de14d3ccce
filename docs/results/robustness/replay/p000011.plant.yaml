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
  seed: 2397606790604805318
  joint_position_rad: 3.923221902680742e-06
  joint_velocity_rad_s: 0.0003545519200519186
  base_position_m: 0.0
  base_attitude_rad: 3.4996384086323024e-05
  base_linear_velocity_m_s: 0.0
  base_angular_velocity_rad_s: 5.68353766461158e-05
  ee_position_m: 0.0
  ee_attitude_rad: 0.0
  contact_force_n: 0.0
  gyro_bias_rad_s:
  - -0.00016134467111408204
  - -0.0002004072852184922
  - -3.8073238024297917e-05
  gyro_bias_drift_rad_s_sqrt_s: 5.481581831608428e-06
  encoder_resolution_rad: 1.2e-05
perturbation:
  payload_mass: 1.0
  payload_inertia: 1.0
  link_mass: {}
  bodies:
    base_link:
      mass: 1.0145204213702084
      inertia: 1.0967781137851929
      com_offset_m:
      - -0.0011618527232774292
      - 0.0033440452430283114
      - 0.007759473293645576
    left_link_1:
      mass: 1.015560087150858
      inertia: 1.0980345493373853
      com_offset_m:
      - -0.0013874112718527565
      - -0.006670183812855746
      - -0.0003272343508401915
    left_link_2:
      mass: 1.0320156158942693
      inertia: 0.9614849979620914
      com_offset_m:
      - 0.007589024246371784
      - 0.0026349839619859232
      - 0.00528495433233264
    left_link_3:
      mass: 1.1279077002967013
      inertia: 0.984933234354289
      com_offset_m:
      - -0.0028993113972029627
      - 0.007083254712878329
      - -0.0009433573897390574
    left_link_4:
      mass: 0.9713534563930136
      inertia: 0.9385513341222385
      com_offset_m:
      - -0.0025764036283789983
      - -0.003106116495041984
      - 0.005912693223382093
    left_link_5:
      mass: 0.940787596309669
      inertia: 0.9616408068984971
      com_offset_m:
      - -0.008845615800718938
      - -0.002468798970929658
      - 0.0009996634070596703
    left_link_6:
      mass: 0.9686739738697888
      inertia: 1.0202079219518614
      com_offset_m:
      - 0.0024817876404198387
      - -0.005837919963418572
      - -0.0007593068355027425
    left_link_7:
      mass: 1.107876857199328
      inertia: 1.0726056891671383
      com_offset_m:
      - -0.0014798685461651876
      - 0.0009587057916372493
      - 0.00036598497057669993
    right_link_1:
      mass: 0.9410567262118256
      inertia: 1.0788607789280351
      com_offset_m:
      - 0.0025766412534249435
      - -0.0016611720738607958
      - 0.0007372491632957362
    right_link_2:
      mass: 1.0039252475091398
      inertia: 1.0559966604326159
      com_offset_m:
      - 0.002845684744533073
      - -0.0007000179767895779
      - 0.002622486819751781
    right_link_3:
      mass: 1.0476514501875631
      inertia: 1.0110324167592515
      com_offset_m:
      - -0.0018689540213889114
      - 0.006014542878812863
      - -0.0023929005291632327
    right_link_4:
      mass: 1.0542075338498476
      inertia: 0.8728917051241221
      com_offset_m:
      - -0.0032257427037080144
      - -0.00565534661622657
      - -0.009425913197329354
    right_link_5:
      mass: 1.0122667254305486
      inertia: 0.938629958977942
      com_offset_m:
      - 0.0048628063689506
      - -0.0009706034048988148
      - -0.006907847936851535
    right_link_6:
      mass: 1.0809334892217006
      inertia: 0.9262038494621847
      com_offset_m:
      - 0.006632049322026232
      - 0.0018135966775321439
      - 0.0031739696136778247
    right_link_7:
      mass: 0.9073618885622463
      inertia: 1.0883132209108881
      com_offset_m:
      - 0.0014247228970123873
      - -0.011525272646945812
      - 0.0005846689971406872
    payload:
      mass: 0.9350448443292003
      inertia: 0.9294226830036172
      com_offset_m:
      - 0.006552651807838097
      - 0.009124553665034533
      - 0.009593293902250421
faults:
- kind: joint_locked
  target: left_joint_4
  from_s: 0.9851313531727325
  scale: 1.0
command_delay_samples: 0
