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
  seed: 2662309803559946670
  joint_position_rad: 8.425374616466813e-06
  joint_velocity_rad_s: 0.0005858126660967249
  base_position_m: 0.0
  base_attitude_rad: 2.004034152993917e-05
  base_linear_velocity_m_s: 0.0
  base_angular_velocity_rad_s: 7.113356201322511e-05
  ee_position_m: 0.0
  ee_attitude_rad: 0.0
  contact_force_n: 0.0
  gyro_bias_rad_s:
  - 3.790685905444338e-05
  - 2.4631185448704433e-05
  - 0.0001737914463857633
  gyro_bias_drift_rad_s_sqrt_s: 2.023348756601805e-06
  encoder_resolution_rad: 1.2e-05
perturbation:
  payload_mass: 1.0
  payload_inertia: 1.0
  link_mass: {}
  bodies:
    base_link:
      mass: 1.074049604825335
      inertia: 1.0901692056506906
      com_offset_m:
      - 0.010115091963503192
      - 0.0049009842192013955
      - 0.0015413445469716531
    left_link_1:
      mass: 1.0373579560851633
      inertia: 0.8613148946650635
      com_offset_m:
      - -0.0005895496232109205
      - 0.004597970477536107
      - -0.006264878665430891
    left_link_2:
      mass: 1.025807423296596
      inertia: 1.0728617508474108
      com_offset_m:
      - -0.003979562294473694
      - 0.0025483365073026482
      - -0.0008457936227078879
    left_link_3:
      mass: 1.0053793043925754
      inertia: 1.024090987707631
      com_offset_m:
      - -5.889844064323541e-05
      - 0.003397061293368166
      - 0.005095476772298236
    left_link_4:
      mass: 1.0806124920646125
      inertia: 1.0851020400279177
      com_offset_m:
      - -0.0015298859247738668
      - 0.0037668861271897215
      - 0.001778869429153949
    left_link_5:
      mass: 1.0344787577652264
      inertia: 0.9454793867135914
      com_offset_m:
      - -0.003926850784409904
      - 0.0009792838450602608
      - -0.011802113178469192
    left_link_6:
      mass: 1.003453472136406
      inertia: 0.8408118076644562
      com_offset_m:
      - 0.002126010399923073
      - -0.002874659061709861
      - 0.0004818164488905473
    left_link_7:
      mass: 0.9604888133514338
      inertia: 0.8380608459006806
      com_offset_m:
      - -0.009434449833312661
      - 0.001541980914506183
      - 0.0017691243590932243
    right_link_1:
      mass: 1.01609158572762
      inertia: 0.9014076149707198
      com_offset_m:
      - -0.0012790403397414758
      - 0.002402908582954854
      - 0.002534944009678
    right_link_2:
      mass: 1.0003096807967256
      inertia: 1.1283078077347197
      com_offset_m:
      - 0.003960409273097036
      - -0.011904682860179016
      - -0.0027581808959162785
    right_link_3:
      mass: 1.0162258205833294
      inertia: 0.9592170183126575
      com_offset_m:
      - -0.001890924150287026
      - -0.0013427197461119474
      - 0.008796561371020422
    right_link_4:
      mass: 0.9729855514884622
      inertia: 0.9971906715650287
      com_offset_m:
      - 0.0026272677144588787
      - 0.022333930169919133
      - -0.002240940859245081
    right_link_5:
      mass: 1.0355621709024367
      inertia: 1.2617451116206135
      com_offset_m:
      - -0.0020516395227933217
      - 0.00407263165962267
      - 0.0037936493995826344
    right_link_6:
      mass: 1.0407130983132955
      inertia: 0.9959476670382998
      com_offset_m:
      - 0.0061398311351200064
      - 0.0024074250826674475
      - -0.005314541297636022
    right_link_7:
      mass: 0.9892804919095686
      inertia: 0.9801076340781623
      com_offset_m:
      - 0.00029951347015022214
      - -0.002014647981459702
      - 0.006793122575523029
    payload:
      mass: 0.9748307331648006
      inertia: 0.9945648107886519
      com_offset_m:
      - 0.002020516600541464
      - -0.0030064114327579745
      - 0.006738349832872477
faults:
- kind: base_axis_lost
  target: tx
  from_s: 1.0844222549947706
  scale: 1.0
command_delay_samples: 0
