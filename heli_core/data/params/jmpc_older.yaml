name: jmpc_older
description: >-
  The older Quanser set used by public MPC examples. Counterweight-heavy by much more than the
  2007 set (hover about -7.46 V per motor): with the motors off it would lift off its table.
  Kept for provenance; loading it is refused (rule: rests on its table at 0 V).
values:
  thrust_per_volt_n_per_v:
    value: 0.1188
    source: "jonathancurrie/jMPC, Examples/Quanser 3DOF Helicopter/setup_embed_heli.m: Kf"
  body_mass_kg:
    value: 1.15
    source: "jonathancurrie/jMPC setup_embed_heli.m: m_h"
  counterweight_mass_kg:
    value: 1.87
    source: "jonathancurrie/jMPC setup_embed_heli.m: m_w"
  arm_body_m:
    value: 0.6604
    source: "jonathancurrie/jMPC setup_embed_heli.m: La = 26.0 in"
  arm_counterweight_m:
    value: 0.4699
    source: "jonathancurrie/jMPC setup_embed_heli.m: Lw = 18.5 in"
  arm_motor_m:
    value: 0.1778
    source: "jonathancurrie/jMPC setup_embed_heli.m: Lh = 7.0 in"
  gravity_m_s2:
    value: 9.81
    source: "jonathancurrie/jMPC setup_embed_heli.m: g"
  elevation_rest_deg:
    value: -27.5
    source: "MODEL_NOTES §3: rest angle about -27.5 deg"
  elevation_upper_stop_deg:
    value: 36.0
    source: "MODEL_NOTES §3: elevation stops about -27.5 deg to +36 deg"
  roll_stop_deg:
    value: 32.0
    source: "MODEL_NOTES §3: pitch (our roll) +-32 deg"
