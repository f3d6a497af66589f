name: quanser_body_heavy
description: >-
  The rig as it rests on its table: Quanser's 2007 configuration values with the helicopter-body
  mass of the other Quanser document (1.426 kg instead of 1.308 kg). Body-heavy by +0.0376 kg m,
  so with the motors off the body falls onto the table at -27.5 deg and stays there; hover
  +2.35 V per motor, within 7 % of the +2.52 V feed-forward that Quanser's own configuration
  file adds (a feed-forward that only fits a body-heavy rig). Why this combination and not the
  others: docs/model.md, "The parameter set".
values:
  thrust_per_volt_n_per_v:
    value: 0.1188
    source: "setup_heli_3d_configuration.m (Quanser 2007, public copy in maxyang27896/Psuedo-Helicopter-Lab, library/): Kf, found experimentally"
  body_mass_kg:
    value: 1.426
    source: "MODEL_NOTES §3, other public values: m_h = 1.426 kg (a Quanser document); chosen over the 2007 file's 1.308 kg, which makes the rig counterweight-heavy (it would fly up at 0 V), see docs/model.md"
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
    source: "MODEL_NOTES §3: the body rests on the table at about -27.5 deg (the lower elevation stop); the paper starts at -27 deg"
  elevation_upper_stop_deg:
    value: 36.0
    source: "MODEL_NOTES §3: elevation stops about -27.5 deg to +36 deg (Quanser's specification: elevation range 63.5 deg)"
  roll_stop_deg:
    value: 32.0
    source: "MODEL_NOTES §3: pitch (our roll) +-32 deg (Quanser's specification: pitch angle range 64 deg, +-32.0 deg)"
