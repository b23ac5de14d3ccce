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
  seed: 1277686176566730973
  joint_position_rad: 7.4747168202423135e-06
  joint_velocity_rad_s: 0.000657909728236735
  base_position_m: 0.0
  base_attitude_rad: 1.9972279864612973e-06
  base_linear_velocity_m_s: 0.0
  base_angular_velocity_rad_s: 5.556541257552903e-05
  ee_position_m: 0.0
  ee_attitude_rad: 0.0
  contact_force_n: 0.0
  gyro_bias_rad_s:
  - 0.00013160963205851456
  - 8.42232830374632e-05
  - 1.9237722570918124e-05
  gyro_bias_drift_rad_s_sqrt_s: 6.281754192742948e-06
  encoder_resolution_rad: 1.2e-05
perturbation:
  payload_mass: 1.0
  payload_inertia: 1.0
  link_mass: {}
  bodies:
    base_link:
      mass: 1.07794168785164
      inertia: 0.9801009178077367
      com_offset_m:
      - -0.0030992957165978602
      - -0.001837069039879774
      - -0.0026504453782756755
    left_link_1:
      mass: 0.9620706605799992
      inertia: 0.9627625493982088
      com_offset_m:
      - 0.0029184739618054634
      - -0.0011515785028114998
      - 0.005569984321272576
    left_link_2:
      mass: 1.0328118010497334
      inertia: 1.0337686613805366
      com_offset_m:
      - -0.006426182631844238
      - -0.0007955191684634325
      - 0.0012844590822084481
    left_link_3:
      mass: 0.9737558118827953
      inertia: 0.8684815757143196
      com_offset_m:
      - -0.006955071449918646
      - 0.00037902902169823573
      - -0.006838018173560938
    left_link_4:
      mass: 1.0602029114117035
      inertia: 1.1286783409653875
      com_offset_m:
      - -0.006917758997997719
      - -0.002109736635962948
      - 0.007111411114307437
    left_link_5:
      mass: 0.9955596300001195
      inertia: 0.9372501868396788
      com_offset_m:
      - -0.002620514468659117
      - 0.0014280928657367006
      - 0.007994976524288898
    left_link_6:
      mass: 1.0321678949120412
      inertia: 0.9736087039313773
      com_offset_m:
      - 0.0006075213036782239
      - -0.0048042562675312496
      - 0.009685091959937418
    left_link_7:
      mass: 1.0458884075159427
      inertia: 1.0865060925113554
      com_offset_m:
      - -0.006457191855215434
      - 0.002905096691291895
      - -0.005321327123712214
    right_link_1:
      mass: 1.0479309228449591
      inertia: 1.0410241953125685
      com_offset_m:
      - -0.0024056257123546278
      - -0.011255949878712496
      - 0.00419015022238746
    right_link_2:
      mass: 0.9563512966747304
      inertia: 0.8832481642155173
      com_offset_m:
      - -0.004728143477709888
      - 0.0026320266655572057
      - 0.0018025680658155705
    right_link_3:
      mass: 1.0285702316033054
      inertia: 1.0891565352352137
      com_offset_m:
      - -0.0010470201140718317
      - 0.0007063822057984523
      - 0.007764849104724362
    right_link_4:
      mass: 0.9317412901216117
      inertia: 0.9741701780397816
      com_offset_m:
      - 0.0011787325542944379
      - 0.0019971030553619182
      - -0.005858596059149015
    right_link_5:
      mass: 1.0405287619219274
      inertia: 1.0208477024024798
      com_offset_m:
      - 0.0010889916925185018
      - -0.0016831933711601256
      - -0.004074500960880183
    right_link_6:
      mass: 1.0472284448409248
      inertia: 1.0016483626813797
      com_offset_m:
      - -0.009138795532964804
      - 0.00992468547548666
      - -0.005181212903500923
    right_link_7:
      mass: 0.9701093770795829
      inertia: 1.043027607418011
      com_offset_m:
      - -0.0010433072356706343
      - 0.005188919287508847
      - -0.007444215366363603
    payload:
      mass: 1.015069475220902
      inertia: 1.098730914036118
      com_offset_m:
      - 0.002982890829376811
      - 0.0004070746616402575
      - 0.0021477343465741575
faults:
- kind: joint_free
  target: left_joint_7
  from_s: 0.7626781932169984
  scale: 1.0
command_delay_samples: 2
