# The identification experiment (issue 25, `heli-sil excite`): the paper's rig, PID and
# disturbance, tracking the excitation reference of heli_core/excitation.py instead of the
# circle, without the mass step. Each value that differs from paper.yaml says why.
name: excite
description: >-
  Identification experiment: the PID tracks a multi-sine, slow sweeps and steps around hover
  (heli_core/excitation.py); `heli-sil identify` reads its bags.
parameter_set:
  value: quanser_body_heavy
  reason: "paper §4 uses 'the 3 DOF helicopter parameters produced by Quanser'. Quanser's 2007 configuration values with the body mass of the other Quanser document (1.426 kg): the only combination of Quanser's public values that rests on its table with the motors off and hovers inside the paper's 5 V saturation with margin before and after the step (+2.35 / +2.77 V); the 2007 file's own 1.308 kg makes the rig counterweight-heavy (it flies up at 0 V), see docs/model.md"
sample_time_s:
  value: 0.01
  reason: "paper §4: sampling time T = 0.01 s"
substeps:
  value: 4
  reason: "open: the paper's MATLAB solver is not stated; RK4 at 2.5 ms: over the 40 s closed loop 4 and 16 sub-steps differ by < 4e-6 rad and the MAE by < 1e-5 deg (1 sub-step: 2.4e-5 rad)"
duration_s:
  value: 238.0
  reason: "the whole experiment: 10 s lead-in, 40 s multi-sine, 26 s of elevation drop and sweep, 126 s of travel sweeps with the lag's content, 36 s of elevation pulses (heli_core/excitation.py); a shorter run records its first part"
saturation_volts:
  value: 5.0
  reason: "paper §4: motor saturation voltage 5 V"
hover_margin_fraction:
  value: 0.2
  reason: "feasibility: hover voltage before and after the step must stay inside 80 % of the saturation, leaving authority to track"
initial_posture_deg:
  value: [-27.0, 0.0, 0.0]
  reason: "paper §4: q_i = [phi theta psi] = [0 -27 0] deg, written here in the project's order [theta, phi, psi]"
seed:
  value: 0
  reason: "default seed of single runs; every random draw (tau_d, NN initial weights) derives from it"
reference:
  radius_pitch_deg:
    value: 20.0
    reason: "open: circle size not stated; the paper calls it a circle, so the same radius in elevation and travel; 20 deg keeps point C inside the rig's elevation range (-27.5 to +36 deg) and the roll it needs well below its +-32 deg stops"
  radius_yaw_deg:
    value: 20.0
    reason: "open: a circle: the same radius as in elevation"
  period_s:
    value: 20.0
    reason: "open: period not stated; 20 s (6.3 deg/s along the circle) is a slow lab trajectory whose required roll stays a few degrees"
  center_pitch_deg:
    value: 0.0
    reason: "open: the circle is centred on the level hover, the trim the LQR is designed at"
  center_yaw_deg:
    value: 0.0
    reason: "open: centred on the start travel angle"
  lead_in_s:
    value: 10.0
    reason: "the climb from the table (-27 deg) to the excitation's hover at +20 deg: in 10 s (0.05 rad/s^2 at most) the nominal PID lifts the heaviest rig of the family (body +2 %, whose hover its trim misses by 1.2 V) off its table at 3.8 V, inside 80 % of the saturation (in 5 s: 4.8 V)"
  direction:
    value: 1
    reason: "open: counter-clockwise seen from above (travel increases first)"
  kind:
    value: excitation
    reason: "identification: a multi-sine, an elevation drop and sweep, slow travel sweeps with the lag's elevation content, and elevation pulses instead of the circle (heli_core/excitation.py gives each amplitude and frequency with its reason)"
  excitation:
    multisine_s:
      value: 40.0
      reason: "the multi-sine's length, 8 s fades included (heli_core/excitation.py)"
    elevation_accel_rad_s2:
      value: 0.012
      reason: "each of the 4 elevation sines asks A q''/(2 Kf La) = 0.08 V per motor: the heaviest rig of the family (body +2 %, hover 3.32 V at +20 deg) then needs at most 3.88 V in closed loop, inside 80 % of the 5 V saturation (heli_core/excitation.py)"
    travel_accel_rad_s2:
      value: 0.012
      reason: "each of the 4 travel sines: on the lightest rig of the family (body -2 %, half the nominal hover thrust) the rules' quasi-static roll during the multi-sine stays below 24.3 deg for 32 seeds, inside 80 % of the +-32 deg stops; the nominal PID rolls it 12.6 deg at most in closed loop (heli_core/excitation.py)"
    travel_sweep_deg:
      value: 30.0
      reason: "the travel sweep's amplitude: +-30 deg in 10 s and 16 s moves (rates to 0.12 rad/s for the friction, about 16 deg of roll on the lightest rig)"
    step_deg:
      value: 14.0
      reason: "depth of the three elevation pulses below the +20 deg hover: a fast start down and a fast stop up cut the thrust (-0.15 rad/s^2, what the lightest rig's gravity allows); the heaviest rig has no room to raise it (heli_core/excitation.py)"
mass_step:
  time_s:
    value: 15.0
    reason: "paper §4: mass disturbance step at t = 15 s"
  value:
    value: 0.178
    reason: "paper §4: 'mass nominal variation of 17.8 %'"
  interpretation:
    value: none
    reason: "identification: no mass step, one rig over the whole bag (the identified set is the rig without the disturbance mass)"
disturbance:
  value:
    value: 0.01
    reason: "paper §4: tau_d ~ N(0; 0.01)"
  meaning:
    value: variance
    reason: "open: N(mu; sigma^2) is the usual notation, so 0.01 is the variance (std 0.1 N m per axis)"
  bound_sigmas:
    value: 3.0
    reason: "paper Property 2 requires a bounded disturbance: normal draws are clipped at 3 std"
friction:
  viscous_n_m_s_per_rad:
    value: [0.022, 0.0071, 0.022]
    reason: "open: the paper only bounds ||F|| <= 3.5 N m (more than the whole 0.785 N m authority); viscous values of the order Quanser measured on its Aero rig's bearings (0.0071 pitch, 0.022 yaw N m s/rad), elevation as travel"
  coulomb_n_m:
    value: [0.01, 0.002, 0.01]
    reason: "open: Coulomb friction about 1 % of the elevation authority, far below the paper's bound, so the body can move"
  coulomb_velocity_scale_rad_s:
    value: 0.01
    reason: "smoothing of sgn(q') by tanh(q'/0.01) so RK4 sees a Lipschitz model"
lqr:
  q_weights:
    value: [100, 500, 2000, 100, 60, 1500, 50, 10]
    reason: "paper §4: Q = diag(100 500 2000 100 60 1500 50 10)"
  q_state_order:
    value: [theta, phi, psi, dtheta, dphi, dpsi, int_theta, int_psi]
    reason: "open: the paper gives no order; it follows Quanser's design procedure (Quanser 2005), whose state order is [elevation, pitch, travel, rates, integrals]"
  r_weights:
    value: [5, 5]
    reason: "paper §4: R = diag(5 5)"
  design_with_friction:
    value: false
    reason: "Quanser's procedure linearises the frictionless model; friction is unknown to the designer"
pid:
  derivative_cutoff_rad_s:
    value: 50.0
    reason: "the controllers see angles only; Quanser differentiates them through 50/(s+50) s"
  feed_reference_rates:
    value: true
    reason: "open: an LQR tracking a moving reference uses the reference state, rates included"
nnpd:
  n_hidden:
    value: 10
    reason: "paper §4: N_h = 10"
  f_gain:
    value: 20.0
    reason: "paper §4: F = k_c I with k_c = 20"
  g_gain:
    value: 20.0
    reason: "paper §4: G = k_c I with k_c = 20"
  e_modification:
    value: 2.0
    reason: "paper §4: k = 2"
  robust_gain:
    value: 0.05
    reason: "paper §4: k_z = 0.05"
  weight_bound:
    value: 10.0
    reason: "paper §4: Z_M = 10"
  derivative_cutoff_rad_s:
    value: 50.0
    reason: "the same rate filter as the PID (eq. 12 and r need rates; only angles are measured)"
  initial_input_weight_scale:
    value: 0.0
    reason: "paper §3.3: W(0) = V(0) = 0 takes the NN out of the circuit at first"
