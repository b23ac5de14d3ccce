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
  seed: 64666650023819260
  joint_position_rad: 7.591114107344115e-06
  joint_velocity_rad_s: 0.0007794193295757437
  base_position_m: 0.0
  base_attitude_rad: 1.517637395309912e-07
  base_linear_velocity_m_s: 0.0
  base_angular_velocity_rad_s: 6.170418011916312e-05
  ee_position_m: 0.0
  ee_attitude_rad: 0.0
  contact_force_n: 0.0
  gyro_bias_rad_s:
  - 9.548090962709268e-05
  - -2.591925434924644e-05
  - 5.6887420355071105e-06
  gyro_bias_drift_rad_s_sqrt_s: 2.8003186816675543e-06
  encoder_resolution_rad: 1.2e-05
perturbation:
  payload_mass: 1.0
  payload_inertia: 1.0
  link_mass: {}
  bodies:
    base_link:
      mass: 0.9352708945428535
      inertia: 1.00694117826349
      com_offset_m:
      - -0.0014718289537985394
      - 0.002099973359248682
      - -0.00210240429660749
    left_link_1:
      mass: 1.01036239307809
      inertia: 1.1702238110970888
      com_offset_m:
      - 0.005888415308795739
      - -0.005383372077297196
      - -0.00647794496687955
    left_link_2:
      mass: 1.0469859985849186
      inertia: 0.9369462376825146
      com_offset_m:
      - -0.0017196547548031461
      - -0.007579594965385549
      - -0.002621195073470567
    left_link_3:
      mass: 1.0213208392820083
      inertia: 1.0359332469383744
      com_offset_m:
      - 0.0036165361362139477
      - -0.005100218584367109
      - -0.004010547847721001
    left_link_4:
      mass: 0.9806504198041552
      inertia: 0.9992111173792548
      com_offset_m:
      - -0.0006420679830350007
      - -0.010149218445087333
      - 0.008455777636189696
    left_link_5:
      mass: 1.0143647417707091
      inertia: 0.8954013158879037
      com_offset_m:
      - -0.003065575899318447
      - -0.0011109018248969384
      - 0.0015284819256053573
    left_link_6:
      mass: 0.9856748883356797
      inertia: 0.9707439605309843
      com_offset_m:
      - 0.000570659206124658
      - -0.000545824460933977
      - 0.0040604799723967105
    left_link_7:
      mass: 1.0366367031454322
      inertia: 0.8911850378720518
      com_offset_m:
      - -0.0024714181305490928
      - -0.00040493120714311806
      - -0.0017106049511872584
    right_link_1:
      mass: 0.8732346227420598
      inertia: 1.0101277973847373
      com_offset_m:
      - -0.0063967413429719365
      - 0.0011942241473065066
      - 0.0002681022100310322
    right_link_2:
      mass: 0.9893962329310148
      inertia: 1.2083499469378771
      com_offset_m:
      - -0.007132561132956565
      - 0.0027619482264375473
      - -0.001429353907177303
    right_link_3:
      mass: 1.0131086104023788
      inertia: 1.150771651076039
      com_offset_m:
      - -0.005211999998774846
      - 0.0009226330893740832
      - 0.004687419040243639
    right_link_4:
      mass: 0.9008526096870676
      inertia: 1.0707799582918962
      com_offset_m:
      - 0.0005952823678792825
      - -0.009905282200841109
      - 0.00048444944688057727
    right_link_5:
      mass: 1.0568241114980854
      inertia: 0.8912929397249063
      com_offset_m:
      - -0.004776069050886207
      - -0.003377236089484733
      - -4.908556096243051e-05
    right_link_6:
      mass: 1.0151836987467417
      inertia: 1.1502268109634652
      com_offset_m:
      - -0.0016329577690777574
      - 0.006245655744081376
      - 0.0012582518492165805
    right_link_7:
      mass: 0.9497618246803289
      inertia: 0.9032891293113734
      com_offset_m:
      - 0.0031321220632629407
      - -0.009899607023258318
      - 0.0003541003180492729
    payload:
      mass: 0.9031664250176896
      inertia: 1.2808745679838516
      com_offset_m:
      - -0.0004746236727457857
      - 0.0019209752052808669
      - -0.0027620501934728175
faults:
- kind: joint_free
  target: left_joint_3
  from_s: 1.248009999882187
  scale: 1.0
command_delay_samples: 1
