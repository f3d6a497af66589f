# A dress-rehearsal truth for examples/rig_driver/actuated_rig_driver.py: not a measured rig.
# Lighter than quanser_body_heavy, with stronger motors and its own friction; its motors have
# the structure the project's model lacks (motors: below, the driver's docstring).
name: dress_rehearsal_lighter
description: >-
  Dress-rehearsal truth (not a measured rig): quanser_body_heavy with the body 1.5 % lighter,
  Kf +3 %, other friction, and motors with a 40 ms rotor lag, a 0.2 V dead band and a curved
  thrust. Its body-heavy imbalance is 0.0235 kg m (quanser_body_heavy: 0.0376): the paper's
  circle needs 27.2 deg of roll on it, beyond the paper scenario's 80 % of the 32 deg stops,
  so a run of that scenario on its identified set takes the remedy the refusal names
  (--param hover_margin_fraction=0.14: the margin is the rules', it changes nothing in a run).
values:
  thrust_per_volt_n_per_v:
    value: 0.122364
    source: "dress-rehearsal truth: quanser_body_heavy's 0.1188 N/V +3 %"
  body_mass_kg:
    value: 1.40461
    source: "dress-rehearsal truth: quanser_body_heavy's 1.426 kg -1.5 %"
  counterweight_mass_kg:
    value: 1.924
    source: "dress-rehearsal truth: quanser_body_heavy's (the identification's anchor)"
  arm_body_m:
    value: 0.6604
    source: "dress-rehearsal truth: quanser_body_heavy's (the identification's anchor)"
  arm_counterweight_m:
    value: 0.4699
    source: "dress-rehearsal truth: quanser_body_heavy's (the identification's anchor)"
  arm_motor_m:
    value: 0.1778
    source: "dress-rehearsal truth: quanser_body_heavy's (the identification's anchor)"
  gravity_m_s2:
    value: 9.81
    source: "dress-rehearsal truth: quanser_body_heavy's"
  elevation_rest_deg:
    value: -27.5
    source: "dress-rehearsal truth: quanser_body_heavy's"
  elevation_upper_stop_deg:
    value: 36.0
    source: "dress-rehearsal truth: quanser_body_heavy's"
  roll_stop_deg:
    value: 32.0
    source: "dress-rehearsal truth: quanser_body_heavy's"
friction:
  viscous_n_m_s_per_rad:
    value: [0.030, 0.0095, 0.016]
    source: "dress-rehearsal truth: other than the paper scenario's [0.022, 0.0071, 0.022]"
  coulomb_n_m:
    value: [0.016, 0.003, 0.007]
    source: "dress-rehearsal truth: other than the paper scenario's [0.01, 0.002, 0.01]"
  coulomb_velocity_scale_rad_s:
    value: 0.01
    source: "dress-rehearsal truth: the paper scenario's smoothing"
motors:
  lag_time_constant_s:
    value: 0.04
    source: "dress-rehearsal truth: a rotor speed lag of the order of small DC-motor propellers"
  dead_band_volts:
    value: 0.2
    source: "dress-rehearsal truth: the command below which the rotor does not turn"
  thrust_curvature_per_v:
    value: 0.05
    source: "dress-rehearsal truth: thrust grows faster than linearly in the rotor speed"
