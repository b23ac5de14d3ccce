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
  seed: 4571866762740411334
  joint_position_rad: 6.8268764214778525e-06
  joint_velocity_rad_s: 0.0002030979231171325
  base_position_m: 0.0
  base_attitude_rad: 3.468519237153159e-05
  base_linear_velocity_m_s: 0.0
  base_angular_velocity_rad_s: 8.173676639610389e-05
  ee_position_m: 0.0
  ee_attitude_rad: 0.0
  contact_force_n: 0.0
  gyro_bias_rad_s:
  - 5.059735671648167e-06
  - -1.3349839867083163e-05
  - -4.601512843304241e-05
  gyro_bias_drift_rad_s_sqrt_s: 7.528025829425096e-06
  encoder_resolution_rad: 1.2e-05
perturbation:
  payload_mass: 1.0
  payload_inertia: 1.0
  link_mass: {}
  bodies:
    base_link:
      mass: 1.0320843287417623
      inertia: 1.0399615628367573
      com_offset_m:
      - -0.0010085828824734806
      - 0.007758246722880323
      - -0.003554725501554369
    left_link_1:
      mass: 0.9340375159947587
      inertia: 1.1257165762445338
      com_offset_m:
      - -0.0014137170397130502
      - 0.010373694193496982
      - -0.004412108226934369
    left_link_2:
      mass: 0.9799229505724416
      inertia: 0.9993681079930121
      com_offset_m:
      - -0.006280377718365966
      - 0.003496290267411184
      - -0.0011650874854278951
    left_link_3:
      mass: 1.0146859573496931
      inertia: 0.9921946431796789
      com_offset_m:
      - -0.002084632947526715
      - -0.007205189769597052
      - -0.00491871399558181
    left_link_4:
      mass: 1.0504478617641384
      inertia: 0.9557974431260733
      com_offset_m:
      - -0.0024241446921161275
      - -0.0023064824864585335
      - -1.751675835437981e-05
    left_link_5:
      mass: 1.0231006437749148
      inertia: 0.9355478417597062
      com_offset_m:
      - 0.0016470936707877
      - -0.004311713193563291
      - 0.004067226915846535
    left_link_6:
      mass: 1.0316295998095
      inertia: 0.9199930230872916
      com_offset_m:
      - 0.006990624063994188
      - -0.005630240471001325
      - -0.0017717843115046229
    left_link_7:
      mass: 1.056040877912328
      inertia: 1.009779200550208
      com_offset_m:
      - 0.004441487939938813
      - -0.00642328410242619
      - 0.002016473551855986
    right_link_1:
      mass: 1.0498635561308631
      inertia: 1.0104971902760047
      com_offset_m:
      - 0.003286821405695473
      - 0.0004041252486236954
      - 0.006274710127741509
    right_link_2:
      mass: 1.0303536337651444
      inertia: 0.9890614183088857
      com_offset_m:
      - 0.00013958335788019174
      - 0.0028610438069158364
      - -0.0012844863963167423
    right_link_3:
      mass: 1.0484252726244347
      inertia: 0.9663540000622877
      com_offset_m:
      - -0.0038411003495523476
      - -0.001452896462415015
      - 0.000662637539403813
    right_link_4:
      mass: 0.9942948340996579
      inertia: 1.0371886249307523
      com_offset_m:
      - 0.0020099085572893166
      - 0.001122663487018689
      - -0.0022352799746938375
    right_link_5:
      mass: 0.9505267977508082
      inertia: 1.138185483239776
      com_offset_m:
      - -0.005839387832298933
      - -0.002387122194533833
      - 0.001767485995352606
    right_link_6:
      mass: 0.8950052673299324
      inertia: 1.12545465340362
      com_offset_m:
      - -0.0008561854972511492
      - 0.004796845467086816
      - 0.01581922752788456
    right_link_7:
      mass: 1.0017364416333046
      inertia: 1.1410917680707535
      com_offset_m:
      - 0.001522473858929026
      - 0.0021456158354384897
      - 0.00535953246481841
    payload:
      mass: 0.9978888756676868
      inertia: 0.9913836844610391
      com_offset_m:
      - -0.0014980983632240286
      - 0.0012794710886678234
      - 0.0045961669561909585
faults:
- kind: joint_free
  target: left_joint_7
  from_s: 1.1347043730586313
  scale: 1.0
command_delay_samples: 1
