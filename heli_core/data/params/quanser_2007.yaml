name: quanser_2007
description: >-
  Quanser's 2007 configuration values for the 3-DOF helicopter as printed. With point masses the
  rig is counterweight-heavy (hover about -2.52 V per motor): with the motors off the body would
  lift off its table, which the real rig does not (the same file adds +2.52 V as feed-forward,
  which only fits a body-heavy rig). Kept for provenance; loading it is refused (rule: rests on
  its table at 0 V). quanser_body_heavy is the usable set, see docs/model.md.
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
  elevation_upper_stop_deg:
    value: 36.0
    source: "MODEL_NOTES §3: elevation stops about -27.5 deg to +36 deg"
  roll_stop_deg:
    value: 32.0
    source: "MODEL_NOTES §3: pitch (our roll) +-32 deg"
