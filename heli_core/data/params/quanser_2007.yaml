name: quanser_2007
description: >-
  Quanser's 2007 configuration values for the 3-DOF helicopter (the set the paper cites as
  "Quanser (2005)" parameters). With point masses the rig is counterweight-heavy: the hover
  voltage per motor is negative (about -2.52 V), see docs/model.md.
values:
  thrust_per_volt_n_per_v:
    value: 0.1188
    source: "setup_heli_3d_configuration.m (Quanser 2007, public copy in maxyang27896/Psuedo-Helicopter-Lab, library/): Kf, found experimentally"
  body_mass_kg:
    value: 1.308
    source: "setup_heli_3d_configuration.m (Quanser 2007): m_h, helicopter body incl. both motor assemblies"
  counterweight_mass_kg:
    value: 1.924
    source: "setup_heli_3d_configuration.m (Quanser 2007): m_w"
  arm_body_m:
    value: 0.6604
    source: "setup_heli_3d_configuration.m (Quanser 2007): La = 26.0 in"
  arm_counterweight_m:
    value: 0.4699
    source: "setup_heli_3d_configuration.m (Quanser 2007): Lw = 18.5 in"
  arm_motor_m:
    value: 0.1778
    source: "setup_heli_3d_configuration.m (Quanser 2007): Lh = 7.0 in"
  gravity_m_s2:
    value: 9.81
    source: "setup_heli_3d_configuration.m (Quanser 2007): g"
  elevation_rest_deg:
    value: -27.5
    source: "MODEL_NOTES §3: rest angle about -27.5 deg (arm on the table); the paper starts at -27 deg"
