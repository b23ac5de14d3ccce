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
  seed: 2059193966342807009
  joint_position_rad: 6.683011144767648e-07
  joint_velocity_rad_s: 0.0003068057450292582
  base_position_m: 0.0
  base_attitude_rad: 3.4354572505880244e-05
  base_linear_velocity_m_s: 0.0
  base_angular_velocity_rad_s: 7.428480649000306e-05
  ee_position_m: 0.0
  ee_attitude_rad: 0.0
  contact_force_n: 0.0
  gyro_bias_rad_s:
  - -4.4130567795749544e-05
  - -5.009640307966085e-06
  - -3.311259182112682e-05
  gyro_bias_drift_rad_s_sqrt_s: 2.514298067171025e-06
  encoder_resolution_rad: 1.2e-05
perturbation:
  payload_mass: 1.0
  payload_inertia: 1.0
  link_mass: {}
  bodies:
    base_link:
      mass: 0.9707585756987923
      inertia: 0.9486832675608942
      com_offset_m:
      - -0.004232498041364839
      - 0.000710664281965481
      - -0.0014843615638208988
    left_link_1:
      mass: 0.9195931017938653
      inertia: 0.9190697944860624
      com_offset_m:
      - -0.0005242065560561096
      - -0.0008907006777082993
      - 0.00238824692282316
    left_link_2:
      mass: 0.9884274881194399
      inertia: 1.0427349191342952
      com_offset_m:
      - 0.0010845824825959924
      - -0.00601415187027419
      - -0.006682783690998395
    left_link_3:
      mass: 0.9429217126309988
      inertia: 0.9618649788941848
      com_offset_m:
      - -0.0006381710627581026
      - -0.002618971560926741
      - 0.006524842707495517
    left_link_4:
      mass: 1.0641484804291186
      inertia: 0.906437966316237
      com_offset_m:
      - 0.0017719263817897238
      - 0.004979364298217033
      - -0.0015316957648830545
    left_link_5:
      mass: 1.0378610925556828
      inertia: 1.2104068455882864
      com_offset_m:
      - 0.0005339423509088785
      - -0.0013813392929483749
      - -0.002748915589174303
    left_link_6:
      mass: 1.0547699033895483
      inertia: 1.0672428778835834
      com_offset_m:
      - 0.0018246474024256744
      - -0.013681789706914048
      - -0.0005841930068958331
    left_link_7:
      mass: 1.0222841299606364
      inertia: 1.0015786921679062
      com_offset_m:
      - -0.006614243152940239
      - 0.002026703191250215
      - -0.004081933839119075
    right_link_1:
      mass: 0.9685024255063643
      inertia: 0.9552513843702976
      com_offset_m:
      - -0.004674874328592453
      - -0.005027146505650161
      - -0.0028647539563763837
    right_link_2:
      mass: 1.0229437132507428
      inertia: 1.1526519896485068
      com_offset_m:
      - 0.0028223274632734334
      - -2.224252517577324e-05
      - 0.009463252806730427
    right_link_3:
      mass: 1.0125981947213114
      inertia: 1.0519684131697087
      com_offset_m:
      - -0.009217137628445235
      - -0.00039458716544710004
      - 0.0013193713401802457
    right_link_4:
      mass: 0.9805758079962581
      inertia: 0.7872835748251904
      com_offset_m:
      - -0.010186329057787826
      - -0.008999923920884396
      - -0.00010716067346892624
    right_link_5:
      mass: 1.034511974343681
      inertia: 1.0204511624788042
      com_offset_m:
      - -0.005877653270664565
      - -0.007792732267451758
      - -0.0067102108267487375
    right_link_6:
      mass: 1.037284699161514
      inertia: 0.8950003118822158
      com_offset_m:
      - -0.0008719831999569754
      - 0.0062704388363686615
      - -0.004940999694143424
    right_link_7:
      mass: 1.1039018274137538
      inertia: 0.955642962959264
      com_offset_m:
      - -0.001850557356364299
      - 0.007302045067454428
      - -0.0026187223636662356
    payload:
      mass: 1.0557264559258
      inertia: 0.9354390625164778
      com_offset_m:
      - -1.7951388439935987e-05
      - 0.0019561093479119967
      - -0.003431136040103006
faults:
- kind: joint_free
  target: left_joint_6
  from_s: 1.3136665703283446
  scale: 1.0
command_delay_samples: 2
