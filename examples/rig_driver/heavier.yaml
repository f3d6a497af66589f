# A dress-rehearsal truth for examples/rig_driver/actuated_rig_driver.py: not a measured rig.
# Heavier than quanser_body_heavy, with stronger motors and its own friction; its motors have
# the structure the project's model lacks (motors: below, the driver's docstring).
name: dress_rehearsal_heavier
description: >-
  Dress-rehearsal truth (not a measured rig): quanser_body_heavy with the body 1.5 % heavier,
  Kf +4 %, other friction, and motors with a 25 ms rotor lag, a 0.3 V dead band and a curved
  thrust.
values:
  thrust_per_volt_n_per_v:
    value: 0.123552
    source: "dress-rehearsal truth: quanser_body_heavy's 0.1188 N/V +4 %"
  body_mass_kg:
    value: 1.44739
    source: "dress-rehearsal truth: quanser_body_heavy's 1.426 kg +1.5 %"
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
    value: [0.017, 0.006, 0.030]
    source: "dress-rehearsal truth: other than the paper scenario's [0.022, 0.0071, 0.022]"
  coulomb_n_m:
    value: [0.006, 0.0025, 0.015]
    source: "dress-rehearsal truth: other than the paper scenario's [0.01, 0.002, 0.01]"
  coulomb_velocity_scale_rad_s:
    value: 0.01
    source: "dress-rehearsal truth: the paper scenario's smoothing"
motors:
  lag_time_constant_s:
    value: 0.025
    source: "dress-rehearsal truth: a rotor speed lag of the order of small DC-motor propellers"
  dead_band_volts:
    value: 0.3
    source: "dress-rehearsal truth: the command below which the rotor does not turn"
  thrust_curvature_per_v:
    value: 0.04
    source: "dress-rehearsal truth: thrust grows faster than linearly in the rotor speed"
