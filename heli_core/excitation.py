"""The identification experiment's reference: what the PID tracks while the bag is recorded.

A pure reference kind beside the circle (``heli_core.reference``), sampled the same way:
``sample(t)`` gives (q_r, q_r', q_r'') as [theta, psi], continuous in position, velocity and
acceleration. The user runs it on a rig not yet known, with the PID designed on the nominal
set; so every budget below holds on a family of rigs, ``BODY_MASS_FAMILY`` (body mass -2 % to
+2 %): the nominal rig is body-heavy by only 0.0376 kg m, so the lightest hovers at 1.18 V
per motor (level) and needs twice the nominal roll for a travel acceleration, the heaviest at
3.53 V. Budgets, on the lightest for the roll and the heaviest for the volts: inside 80 %
of the +-32 deg roll stops and of the 5 V saturation, both in closed loop without the
disturbance (its own answer, +-2 V per motor and 5-7 deg of roll, comes on top: on the +1.5 %
and +2 % rigs it alone touches the saturation while they merely hover, whatever the
excitation). The scenario's rules hold on the nominal set; they read what the loop follows
quasi-statically and the lag's sines (3.) as the linear closed loop answers them
(heli_core.closed_loop), and accept every rig of the family but the heaviest, whose 4.16 V
takes the remedy they name (hover_margin_fraction 0.16); counted as followed, the sines would
need 4.72 V on the nominal set itself. Hovering at
``HOVER_THETA_DEG`` (+20 deg) rather than level lowers every rig's hover by cos 20 deg: the
heaviest has 0.68 V of room instead of 0.47, the roll a travel acceleration needs hardly
changes (the travel inertia and the thrust's lateral part both scale with cos^2(theta)).
After a lead-in from the start posture to that hover, it strings together:

1. **multi-sine** (``multisine_s``): sines in elevation and in travel, random phases from
   the seed, faded in and out over ``FADE_S`` (8 s: with 5 s the fades' own accelerations
   lifted the travel's peak over 40 seeds to 5.5 times a component's, with 8 s 4.3 times).
   - elevation 0.08, 0.15, 0.25, 0.4 Hz, each at ``elevation_accel_rad_s2`` (0.012 rad/s^2:
     A q'' / (2 Kf La) = 0.08 V per motor each), capped at 6 deg; the loop follows up to
     about 0.2 Hz (|theta / theta_r| = 1.36, 0.85, 0.61, 0.53), above it answers with volts.
     The heaviest rig then needs at most 3.88 V (16 seeds).
   - travel 0.08, 0.11, 0.15, 0.2 Hz, each at ``travel_accel_rad_s2`` (0.012 rad/s^2). On the
     lightest rig the nominal PID's travel loop is slow (half the thrust turns roll into
     travel acceleration): it rolls 2.5 times the quasi-static asin(J_psi psi'' / (Kf La V_s))
     at 0.03 Hz, 1.05 at 0.08, 0.38 at 0.2 Hz; hence nothing below 0.08 Hz (with 0.05 Hz and
     5 s fades, 0.015 rad/s^2 rolled it 30 deg). In closed loop it rolls at most 12.6 deg (16
     seeds); the binding budget is the rules' quasi-static roll on it during the multi-sine,
     whose vertical thrust the elevation sines lower: 24.3 deg at most (32 seeds).
2. **drop and climb** (the dead band, gravity): from the hover down to -15 deg in ``DROP_S``
   (8 s) with the rate built up in ``DROP_ONSET_S`` (1.9 s): -0.15 rad/s^2, what the lightest
   rig's gravity allows (G cos(theta) / A = 0.165 rad/s^2 at +20 deg: beyond it the rule's
   quasi-static thrust turns negative), then +0.05 rad/s^2 slowing (+0.31 V). Thrust is cut,
   which every rig has room for: the nominal motors go down to 1.2 V, the lightest to 0.15 V,
   the heaviest to 2.35 V; with the disturbance's +-1.5 V on top the nominal ones reach 0 V.
   Hold, then a slow climb back to the hover (14 s): gravity's cos(theta), -15 to +20 deg.
3. **travel sweeps** (friction) at the hover: +-``travel_sweep_deg`` (30 deg, in 10 s and 16
   s: rates to 0.12 rad/s), then a full turn each way in ``TURN_S`` (40 s: the rates pass
   through every value from 0 to 0.29 rad/s both ways; Coulomb friction is the same at every
   rate, viscous grows with it). They sit near the lightest rig's travel resonance: 17.4 deg
   of roll at most (8 seeds; a half turn in 16 s, 0.37 rad/s, put it on its stop).
   **The motor lag's content** rides on them: elevation sines at ``LAG_HZ`` (1, 2 Hz) of
   ``LAG_ACCEL_RAD_S2`` (0.3 rad/s^2) each, faded over 2 s. Above the loop's bandwidth the
   body follows a fraction of them and the PID's answer sets the volts: 0.51 and 0.26 V per
   motor (the linear loop of heli_core.closed_loop says 0.52 and 0.26). A first-order lag of
   20-50 ms shifts the thrust 7-17 deg at 1 Hz and 14-32 deg at 2 Hz. What the choice rests
   on (issue 32): the NNPD's elevation error moves about 3 % per ms of lag, so the lag must be
   known to a few ms, and the lag's signature is the thrust's rate (volts times 2 pi f): at a
   given volts budget a higher frequency carries more of it, until the angles' answer sinks
   into the encoders' counts. In process on the lighter dress-rehearsal truth (40 ms,
   4096-count encoders, two bags, the half-width of the 95 % interval): 7.4 ms at 0.5 and
   1 Hz with 0.1 rad/s^2 (the former content); at the same volts 5.7 ms at 0.75/1.5 Hz and
   4.8 ms at 1/2 Hz; 4.9 ms at 1.5/3 Hz, where Hansen's test starts to fail (p 0.001: the
   quantisation is not white there); 3.6 ms at 1/2 Hz with 0.3 rad/s^2, chosen (these
   before heli_core.identify.smoothing's fix; after it 3.7 ms, 38.8 [35.1, 42.4]). Its cost:
   the heaviest rig's lag-content peaks reach 4.18 V in closed loop (84 % of the
   saturation; 80 % everywhere else) and with the disturbance it saturates on 1.5 % of its
   samples (the identification uses the applied, saturated volts). The seed shifts the pair
   in time only: the 2 Hz sine's phase is tied to the 1 Hz one's (``LAG_PHASE_RAD``) so that
   their accelerations add to 1.125 of one upward, where the heavier rigs lack room (random
   phases: up to 2), and to 2 downward. On the family the simulated volts stay below the
   saturation without the disturbance (tests/test_excitation.py).
4. **elevation pulses** (Kf, the dead band): ``N_PULSES`` times ``step_deg`` (14 deg) down in
   ``PULSE_S`` (5 s) with the rate built up in ``PULSE_ONSET_S`` (1.25 s), and back up with a
   1.25 s stop: each fast start down and fast stop up asks -0.15 rad/s^2 (a thrust cut, as
   deep as the lightest rig's gravity allows), the slow halves +0.05 rad/s^2. Statics give
   only the ratio of gravity to Kf; elevation volts content gives Kf, and upward room is what
   the heaviest rig lacks (3.98 V here): six cuts of about 0.8 V with +0.3 V between. The
   nominal motors go down to 1.4 V, the lightest to 0.3 V (a travel move with each cut, to
   take one motor lower still, would ask the quasi-static rule for 44 deg of roll: the
   thrust it tilts is the one cut).

238 s in all. The seed (the scenario's) draws the multi-sine's and the lag content's phases:
several seeds, independent bags.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from heli_core.config import require
from heli_core.reference import _quintic_blend

Array = NDArray[np.float64]

# the rigs the experiment must serve, body mass relative to the nominal set's: -2 % halves the
# nominal imbalance (so doubles the roll a travel acceleration needs; at -4 % the rig balances),
# +2 % hovers 0.47 V under 80 % of the saturation (at +2.8 % the hover alone fills the margin)
BODY_MASS_FAMILY = (0.98, 1.02)
HOVER_THETA_DEG = 20.0  # the multi-sine, the travel moves and the pulses hover here
ELEVATION_HZ = (0.08, 0.15, 0.25, 0.4)
TRAVEL_HZ = (0.08, 0.11, 0.15, 0.2)
ELEVATION_CAP_RAD = float(np.deg2rad(6.0))
FADE_S = 8.0  # the multi-sine fades in and out over this (quintic)
LAG_HZ = (1.0, 2.0)  # the motor lag's elevation content, riding on the travel moves
LAG_ACCEL_RAD_S2 = 0.3  # the reference's acceleration amplitude of each (docstring)
LAG_FADE_S = 2.0
# the 2 Hz sine's phase against twice the 1 Hz one's: their accelerations' sum then peaks at
# 1.125 of one upward (the heavier rigs' thrust) and at 2 downward (random phases: up to 2 both)
LAG_PHASE_RAD = float(-np.pi / 2)
DROP_THETA_DEG = -15.0  # the drop's goal
DROP_S, DROP_ONSET_S = 8.0, 1.9  # the drop takes DROP_S, its rate builds up in DROP_ONSET_S
PULSE_S, PULSE_ONSET_S, N_PULSES = 5.0, 1.25, 3  # each pulse's move down and back up
TURN_DEG, TURN_S = 360.0, 40.0  # a full turn of travel, each way


class Move(NamedTuple):
    """One point-to-point move from the last goal: a quintic, or one with a sharp end."""

    duration_s: float
    theta_deg: float  # the goal, from level hover
    psi_deg: float
    # > 0: the rate builds up in onset_s and decays over the rest; < 0: the same backwards
    # (a slow start, a stop in -onset_s); 0: a quintic
    onset_s: float = 0.0


def _onset_blend(t: Array, duration_s: float, onset_s: float) -> tuple[Array, Array, Array]:
    """0 to 1 over ``duration_s``: the rate rises in ``onset_s`` and falls over the rest.

    The rate is a quintic blend up (0 to its peak in ``onset_s``) then down (to 0 over
    ``duration_s - onset_s``), each with zero slope at its ends: position, rate and
    acceleration are continuous. Peak rate 2/duration_s; peak accelerations 3.75 /
    (duration_s onset_s) speeding up and 3.75 / (duration_s (duration_s - onset_s)) slowing.
    """
    a, b = onset_s, duration_s - onset_s
    t = np.clip(t, 0.0, duration_s)
    rise = t < a
    u = np.where(rise, t / a, (t - a) / b)
    blend = u**3 * (10.0 - 15.0 * u + 6.0 * u**2)
    slope = 30.0 * u**2 * (1.0 - u) ** 2
    area = u**4 * (2.5 - 3.0 * u + u**2)  # integral of the blend over [0, u]
    integral = np.where(rise, a * area, 0.5 * a + (t - a) - b * area)
    rate = np.where(rise, blend, 1.0 - blend)
    accel = np.where(rise, slope / a, -slope / b)
    inside = (t > 0.0) & (t < duration_s)
    half = 0.5 * duration_s
    return (integral / half, np.where(inside, rate / half, 0.0),
            np.where(inside, accel / half, 0.0))


def _faded_sines(u: Array, length_s: float, fade_s: float, w: Array, amp: Array,
                 phase: Array, axis: Array) -> tuple[Array, Array, Array]:
    """Sum of sines over [0, length_s] of ``u``, faded in and out: (pos, vel, acc) (..., 2).

    Component i is amp_i sin(w_i u + phase_i) on axis_i (0 theta, 1 psi), times a window
    that rises and falls over ``fade_s`` (quintic), zero outside.
    """
    pos = np.zeros(u.shape + (2,))
    vel, acc = np.zeros_like(pos), np.zeros_like(pos)
    inside = (u > 0) & (u < length_s)
    up, dup, ddup = _quintic_blend(u, fade_s)
    down, ddown, dddown = _quintic_blend(length_s - u, fade_s)
    win, dwin = up * down, dup * down - up * ddown
    ddwin = ddup * down - 2 * dup * ddown + up * dddown
    for wi, ai, pi, ax in zip(w, amp, phase, axis, strict=True):
        arg = wi * u + pi
        m, dm, ddm = ai * np.sin(arg), ai * wi * np.cos(arg), -ai * wi**2 * np.sin(arg)
        pos[..., ax] += np.where(inside, win * m, 0.0)
        vel[..., ax] += np.where(inside, dwin * m + win * dm, 0.0)
        acc[..., ax] += np.where(inside, ddwin * m + 2 * dwin * dm + win * ddm, 0.0)
    return pos, vel, acc


@dataclass(frozen=True)
class ExcitationReference:
    """The identification experiment's reference (see the module docstring)."""

    start_theta_rad: float
    start_psi_rad: float
    seed: int
    lead_in_s: float = 10.0
    multisine_s: float = 40.0
    elevation_accel_rad_s2: float = 0.012
    travel_accel_rad_s2: float = 0.012
    travel_sweep_deg: float = 30.0
    step_deg: float = 14.0  # the pulses' depth below the hover (0: none)
    # the point-to-point part, each move from the last goal
    moves: tuple[Move, ...] = field(init=False, repr=False)
    # the travel moves, which the lag content rides on: (start after the multi-sine, length) s
    lag_window_s: tuple[float, float] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        require(self.lead_in_s > 0 and self.multisine_s > 2 * FADE_S,
                f"lead_in_s must be > 0 and multisine_s > {2 * FADE_S} s")
        require(self.elevation_accel_rad_s2 >= 0 and self.travel_accel_rad_s2 >= 0,
                "excitation accelerations must be >= 0")
        require(self.travel_sweep_deg >= 0 and self.step_deg >= 0,
                "travel_sweep_deg and step_deg must be >= 0")
        sw, st, hv = self.travel_sweep_deg, self.step_deg, HOVER_THETA_DEG
        # from the multi-sine's hover: the drop, then gravity's sweep back up to it
        drop = (Move(1.0, hv, 0.0), Move(DROP_S, DROP_THETA_DEG, 0.0, DROP_ONSET_S),
                Move(3.0, DROP_THETA_DEG, 0.0))
        climb = (Move(14.0, hv, 0.0),)
        sweep = (Move(10.0, hv, sw), Move(2.0, hv, sw), Move(16.0, hv, -sw),
                 Move(2.0, hv, -sw), Move(10.0, hv, 0.0)) if sw > 0 else ()
        turns = (Move(TURN_S, hv, TURN_DEG), Move(2.0, hv, TURN_DEG), Move(TURN_S, hv, 0.0),
                 Move(2.0, hv, 0.0))
        pulses = (Move(PULSE_S, hv - st, 0.0, PULSE_ONSET_S), Move(1.0, hv - st, 0.0),
                  Move(PULSE_S, hv, 0.0, -PULSE_ONSET_S), Move(1.0, hv, 0.0)) * N_PULSES
        travel = (Move(2.0, hv, 0.0),) + sweep + turns
        object.__setattr__(self, "moves", drop + climb + travel + pulses)
        object.__setattr__(self, "lag_window_s", (sum(m.duration_s for m in drop + climb),
                                                  sum(m.duration_s for m in travel)))

    @property
    def duration_s(self) -> float:
        """Length of the whole experiment."""
        return self.lead_in_s + self.multisine_s + sum(m.duration_s for m in self.moves)

    def _multisine(self) -> tuple[Array, Array, Array, Array]:
        """Frequencies (rad/s), amplitudes (rad), phases (rad), axis (0 theta, 1 psi)."""
        rng = np.random.default_rng(np.random.SeedSequence([self.seed, 0x1D]))
        w = 2 * np.pi * np.array(ELEVATION_HZ + TRAVEL_HZ)
        axis = np.array([0] * len(ELEVATION_HZ) + [1] * len(TRAVEL_HZ))
        accel = np.where(axis == 0, self.elevation_accel_rad_s2, self.travel_accel_rad_s2)
        amp = accel / w**2
        amp = np.where(axis == 0, np.minimum(amp, ELEVATION_CAP_RAD), amp)
        return w, amp, rng.uniform(0, 2 * np.pi, len(w)), axis

    def lag_sines(self) -> tuple[Array, Array, Array]:
        """Frequencies (rad/s), amplitudes (rad), phases (rad) of the elevation lag content.

        The seed shifts the pair in time; the 2 Hz sine's phase is tied to the 1 Hz one's
        (``LAG_PHASE_RAD``) so that their accelerations add to at most 1.125 of one upward.
        """
        rng = np.random.default_rng(np.random.SeedSequence([self.seed, 0x1A6]))
        w = 2 * np.pi * np.array(LAG_HZ)
        shift = rng.uniform(0, 2 * np.pi)
        return w, LAG_ACCEL_RAD_S2 / w**2, np.array([shift, 2 * shift + LAG_PHASE_RAD])

    def lag_answer(self, time_s: float | Array, gain: NDArray[np.complex128]) -> Array:
        """What a linear system with ``gain`` (complex, per lag sine) puts out for the lag content.

        Each sine's amplitude times |gain|, its phase moved by arg(gain), in the same window
        (the window's slow fades are taken as steady state): the loop's answer to content it
        does not follow (heli_core.closed_loop).
        """
        t = np.asarray(time_s, dtype=float)
        w, amp, phase = self.lag_sines()
        lag_start, lag_length = self.lag_window_s
        u = t - self.lead_in_s - self.multisine_s - lag_start
        pos, _, _ = _faded_sines(u, lag_length, LAG_FADE_S, w, amp * np.abs(gain),
                                 phase + np.angle(gain), np.zeros(len(w), dtype=int))
        return pos[..., 0]

    def sample(self, time_s: float | Array, lag: bool = True) -> tuple[Array, Array, Array]:
        """(q_r, q_r', q_r'') at ``time_s``, each (..., 2) for [theta, psi].

        ``lag=False`` leaves the lag content out (what the loop follows: the rules read it
        quasi-statically and add the loop's answer to the lag content, ``lag_answer``).
        """
        t = np.asarray(time_s, dtype=float)
        pos = np.zeros(t.shape + (2,))
        vel, acc = np.zeros_like(pos), np.zeros_like(pos)
        start = np.array([self.start_theta_rad, self.start_psi_rad])
        # lead-in: quintic from the start to the multi-sine's hover at psi = start
        level = np.array([0.0, self.start_psi_rad])
        hover = level + np.deg2rad([HOVER_THETA_DEG, 0.0])
        s, ds, dds = _quintic_blend(t, self.lead_in_s)
        pos += start + s[..., None] * (hover - start)
        vel += ds[..., None] * (hover - start)
        acc += dds[..., None] * (hover - start)
        # multi-sine, faded in and out
        t0 = self.lead_in_s
        w, amp, phase, axis = self._multisine()
        for part, into in zip(_faded_sines(t - t0, self.multisine_s, FADE_S, w, amp, phase,
                                           axis), (pos, vel, acc), strict=True):
            into += part
        # the lag's elevation content, riding on the travel moves
        t1 = t0 + self.multisine_s
        w, amp, phase = self.lag_sines()
        lag_start, lag_length = self.lag_window_s
        content = _faded_sines(t - t1 - lag_start, lag_length, LAG_FADE_S, w,
                               amp if lag else 0.0 * amp, phase, np.zeros(len(w), dtype=int))
        for part, into in zip(content, (pos, vel, acc), strict=True):
            into += part
        # point-to-point moves from the multi-sine's hover, goals from level hover
        last = hover
        for duration, th_deg, ps_deg, onset in self.moves:
            goal = level + np.deg2rad([th_deg, ps_deg])
            if onset == 0.0:
                s, ds, dds = _quintic_blend(t - t1, duration)
            elif onset > 0.0:
                s, ds, dds = _onset_blend(t - t1, duration, onset)
            else:  # the same played backwards: a slow start and a sharp stop
                s, ds, dds = _onset_blend(t1 + duration - t, duration, -onset)
                s, dds = 1.0 - s, -dds
            pos += s[..., None] * (goal - last)
            vel += ds[..., None] * (goal - last)
            acc += dds[..., None] * (goal - last)
            last, t1 = goal, t1 + duration
        return pos, vel, acc
