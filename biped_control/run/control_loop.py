# Copyright 2026 The biped_control Authors
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

"""The control computer of Fig. 18 in one process, without ROS: the reference loop.

Blocks of Fig. 18 and their code
    * function generators: ``phi_j(t)`` = :meth:`synthesis.synergy.Synergy.evaluate`, the
      Fourier series of the synergy, periodic in T
      (:class:`biped_control.blocks.program.FunctionGenerators`).
    * "proper signal generator": the equivalent input ``K_j(t)`` of the nominal servo loads
      ``F_Lj(t)`` (:class:`biped_control.blocks.program.LoadFeedforward`,
      :func:`biped_control.blocks.servo.equivalent_input`), superimposed on ``phi_j(t)``.
    * phi_j servos: one :class:`blocks.servo.PneumaticServo` per drive (six leg joints,
      psi, theta), position command ``u = phi_j + K_j``, compensating moment ``dM_j`` added to
      the valve demand; gains from :func:`biped_control.blocks.program.make_servo_params`.
      The servo's position channel (:func:`blocks.servo.valve_demand`) acts on the reading of
      the tick; its tachometer loop, lag and saturation are the drive's, simulated with the
      plant (``rate_loop='drive'``, the default; blocks/servo.py says why).
    * the plant: :class:`biped_control.plant.simulation.Plant` (MuJoCo).
    * the compensating block (optional): :class:`blocks.compensation.GyroCompensation`
      (eqs. 19-30 with the gyroscope and the joint transducers) or
      :class:`biped_control.blocks.compensation.TransducerCompensation` (eqs. 35-39 with the pad
      forces, by the transducer_feedback node's :class:`blocks.transducer.TransducerBlock`,
      then eq. 30).

Timing
    One control tick every ``control_dt`` (default 2 ms, a multiple of the plant's 1 ms step).
    At tick k (``t_k = k control_dt``): read the sensors, evaluate the programs at ``t0 + t_k``,
    compute ``dM`` and each servo's valve demand, and hold the demands over the ``control_dt /
    timestep`` physics steps (zero-order hold), the drives stepping at each on the rate of the
    instant (:meth:`PneumaticServo.drive`).  With ``rate_loop='servo'`` each servo is
    advanced by ``control_dt`` instead (:meth:`PneumaticServo.step`) and its torque held.
    Everything is deterministic.  This is the lock-step the node graph reproduces.

:func:`run` returns the recorded arrays; :func:`summarize` the figures the experiment reports
(how long the biped walks, RMS tracking error, CoP against the ZMP law by measured contact,
foot tipping).  What the loop measures — why the servo defaults are what they are, the delay
margin, the compensating block's modes — is in docs/benchmarks.md and docs/bench/closed_loop.md,
with the commands that reproduce it.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
import math
from typing import Sequence

import numpy as np

from ..blocks.compensation import CompensationParams, GyroCompensation, TransducerCompensation
from ..blocks.load_estimate import LoadEstimator
from ..blocks.program import (FunctionGenerators, KnotProgram, LoadFeedforward,
                              make_servo_params, stack_servo_params)
from ..blocks.servo import (COMMAND_HOLDS, demand_rate, held_demand, load_shares,
                            PneumaticServo, ServoParams, stance_command, valve_demand)
from ..blocks.transducer import all_loaded, LOAD_THRESHOLD, measured_support
from ..plant.model import BipedModel, COORDS, SIDES
from ..params import load_limits
from ..plant.simulation import Plant
from ..synergy_file import Synergy

#: Compensation modes of :func:`run` ('auto': the transducer path while the anchor foot's three
#: pads are loaded, the gyro path otherwise, as the compensator node does).
COMPENSATION_MODES = ('none', 'gyro', 'transducer', 'auto')
#: Codes of the compensation path that acted at a tick (``run(...)['path']``).
PATHS = ('none', 'gyro', 'transducer')
_N8 = len(COORDS)
_ANKLES = [COORDS.index('l_ankle_pitch'), COORDS.index('r_ankle_pitch')]   # stance_gain's drives


def _read_sensors(plant: Plant) -> tuple:
    """Return one reading of every sensor the control computer uses."""
    q, dq = plant.joint_state()
    gyro, _, quat = plant.imu()
    return (q, dq, plant.transducer_forces(), gyro, quat, plant.pad_positions(),
            {sd: plant.sole_pose(sd) for sd in SIDES})


def _footprint_law(law_rel: np.ndarray, code: int, pads: np.ndarray, sole: np.ndarray,
                   R: np.ndarray, d1: float, d2: float) -> np.ndarray:
    """Return the world point of the ZMP law ``law_rel`` (relative to the anchor's footprint N).

    The footprint is the anchor foot's flat pose on the ground: its heading is the foot's yaw,
    its point N is placed from the contact the program prescribes (contact ``code``,
    :data:`synthesis.synergy.CONTACT_CODES`): the heel pad A (d1 behind N) while the foot
    rolls on its heel, the middle of the toe pads B, C (d2 ahead of N) while it rolls on its
    toes, the sole point itself otherwise.  (The pad's rolling, r times the foot pitch, is
    neglected: under 4 mm.)
    """
    yaw = math.atan2(R[1, 0], R[0, 0])
    c, s = math.cos(yaw), math.sin(yaw)
    ex, ey = np.array([c, s, 0.0]), np.array([-s, c, 0.0])
    if code == -1:
        base = pads[0] + d1 * ex
    elif code == 1:
        base = 0.5 * (pads[1] + pads[2]) - d2 * ex
    else:
        base = np.array([sole[0], sole[1], 0.5 * (pads[1, 2] + pads[2, 2])])
    return base + law_rel[0] * ex + law_rel[1] * ey + np.array([0.0, 0.0, law_rel[2]])


@dataclass(frozen=True)
class Push:
    """A perturbation for :func:`run`: ``force`` [N] on ``body`` from ``t`` for ``duration``."""

    t: float
    body: str = 'trunk'
    force: tuple = (0.0, 0.0, 0.0)
    duration: float = 0.1


def run(syn: Synergy, duration: float, control_dt: float = 0.002, feedforward: bool = True,
        compensation: str = 'none', servo_params: Sequence[ServoParams] | None = None,
        push: Push | Sequence[Push] | None = None, bm: BipedModel | None = None,
        bandwidth_hz: float = 6.0, frontal_bandwidth_hz: float | None = 1.0,
        inertia: str | Sequence[float] = 'geometric',
        comp_params: CompensationParams | None = None, t0: float = 0.0,
        stop_on_fall: bool = True, rigid_parallelogram: bool = True,
        torque0: str = 'loads', sensor_delay: float = 0.0,
        plant_mass_scale: float = 1.0, load_estimate: float = 0.0,
        program_knots: float = 0.0, engage_margin: float | None = None,
        rate_loop: str = 'drive', stance_gain: float = 1.0,
        program_at_reading: bool = False, late_share: float = 0.0,
        command_hold: str = 'first_order', seed: int = 0) -> dict:
    """Run the loop of Fig. 18 for ``duration`` seconds of simulated time; return the record.

    ``feedforward`` switches the signal generator (``K_j = 0`` when off, at the same gains).
    ``compensation`` is one of :data:`COMPENSATION_MODES` (weights ``comp_params``).
    ``servo_params`` (8, COORDS) default to :func:`make_servo_params` with ``bandwidth_hz``,
    ``frontal_bandwidth_hz`` and ``inertia``.  The plant starts in the synergy's state at phase
    ``t0`` (:meth:`Plant.reset_from_synergy`); the servos start at the nominal loads
    (``torque0='loads'``, the state they would be in on the program) or at zero (``'zero'``).
    ``rigid_parallelogram`` is passed to :class:`Plant`; ``push`` (one or several
    :class:`Push`) perturbs the plant.  With ``stop_on_fall`` the run ends at the first tick
    where :meth:`Plant.fallen` holds.  ``sensor_delay`` (seconds, a multiple of the plant's
    timestep) feeds the servos and the compensating block with the sensor reading of that much
    earlier (a transport delay such as a message hop of the node graph; 0: the reading of the
    same tick, i.e. lock-step); deterministic.  ``plant_mass_scale`` scales every mass and
    inertia of the simulated biped, not of the model the synergy and K_j come from.
    ``program_knots`` (seconds; 0: off) makes the servos play the program and K_j as the
    node graph's do: cubic Hermite between knots this far apart (the generators' ``window /
    (points - 1)``, :class:`biped_control.blocks.program.KnotProgram`), with the clock in
    integer ns; the loop then reproduces the composed lock-step graph tick for tick (t0 = 0,
    no load estimate).  ``load_estimate`` (seconds; 0: off) estimates the loads from the
    transducers: the ratio of their total to the vertical ground force the synergy plans at
    the same phase, low-passed with this time constant
    (:class:`biped_control.blocks.load_estimate.LoadEstimator`), scales every F_Lj of K_j.
    Every inverse-dynamics load scales with a uniform mass error, so this corrects one once
    the estimate has settled (``load_scale`` in the record).  ``engage_margin`` (None: always
    engaged) engages the compensating block only while the stability margin of the measured
    state (blocks.margin.MarginMonitor, eqs. 72-74, the stability_monitor node's) is below this
    coefficient, as the paper has it after eq. 74:
    inside the region of Fig. 14 "the perturbations ... will be automatically compensated",
    and the compensation "should be engaged earlier" than its boundary, at the dashed line;
    ``margin`` (N,) in the record.  ``rate_loop`` says where the servos' tachometer loop
    closes: ``'drive'`` (the default, as the node graph has it) at the drive, on the rate of
    the instant, simulated with the plant at every physics step, the servos sending the
    position channel ``kp (u - phi) + dM`` of the delayed reading
    (:func:`biped_control.blocks.servo.valve_demand`); ``'servo'`` the whole PD law on the
    delayed reading, as the package had it before (it has no delay margin:
    docs/bench/delay_modes.md).  Without delay the two differ only by the rate being
    sampled at every physics step instead of every tick.  ``stance_gain`` (1: off) raises the
    ankles' feedback gain to this multiple of kp in proportion to the share of the measured
    ground force on their foot (:func:`biped_control.blocks.servo.stance_command`; measured in
    docs/benchmarks.md, "The stance ankle's net stiffness", not a default).  With
    ``program_at_reading`` the servos take their position error against the program at the
    time of the reading they act on, ``phi_j(t - sensor_delay) - phi``, instead of at the
    tick (the feedforward K_j stays the tick's): a delayed reading then no longer counts the
    program's own motion over the delay as an error (measured in the same section).
    ``late_share`` (0: off; ``rate_loop='drive'`` only) models the real-time graph's late
    commands: each tick after the first is drawn late with this probability (numpy's
    generator seeded with ``seed``, so deterministic): its demands arrive after the plant has
    stepped it, so the plant steps it on the previous tick's (the newest it has, one tick old)
    and they are the newest for the next tick; held as the plant simulator's
    ``command_hold`` does:
    ``'first_order'`` with the rate the servo sends with them (blocks.servo.demand_rate and
    held_demand: extrapolated for up to HOLD_HORIZON_S), ``'zero_order'`` at their value;
    ``late`` (N,) in the record marks the ticks drawn (measured in docs/bench/late_commands.md).

    Returns a dict of arrays over the ticks: ``t`` (N,), ``q``, ``dq``, ``q_ref``, ``torques``,
    ``dM`` (N, 8), ``zmp`` (measured CoP, N x 3, NaN without support), ``zmp_ref`` (the law
    placed at the measured anchor foot), ``forces`` (N, 6), ``base_pos`` (N, 3), ``base_quat``
    (N, 4), ``anchor`` (N,) 0/1, ``tipping`` (N, 2: xi_s, xi_f of the anchor foot); scalars
    ``fallen`` (bool), ``t_fall`` (s, NaN if upright), ``control_dt``; and ``servo_params``.
    """
    if compensation not in COMPENSATION_MODES:
        raise ValueError(f'compensation must be one of {COMPENSATION_MODES}, got '
                         f'{compensation!r}')
    if not sensor_delay >= 0:
        raise ValueError(f'sensor_delay must be >= 0 s, got {sensor_delay}')
    if not stance_gain > 0.0:
        raise ValueError(f'stance_gain must be > 0, got {stance_gain}')
    if rate_loop not in ('drive', 'servo'):
        raise ValueError(f"rate_loop must be 'drive' or 'servo', got {rate_loop!r}")
    if torque0 not in ('loads', 'zero'):
        raise ValueError(f"torque0 must be 'loads' or 'zero', got {torque0!r}")
    if not 0.0 <= late_share < 1.0 or (late_share and rate_loop != 'drive'):
        raise ValueError(f"late_share must be in [0, 1), with rate_loop 'drive', got "
                         f'{late_share}')
    if command_hold not in COMMAND_HOLDS:
        raise ValueError(f'command_hold must be one of {", ".join(COMMAND_HOLDS)}, got '
                         f'{command_hold!r}')
    bm = bm if bm is not None else BipedModel()
    syn.check_biped(bm.params, "the reference loop's model")
    sp = list(servo_params) if servo_params is not None else \
        make_servo_params(syn, bandwidth_hz, frontal_bandwidth_hz, inertia=inertia)
    if len(sp) != _N8:
        raise ValueError(f'need {_N8} servo parameter sets, got {len(sp)}')
    bank = stack_servo_params(sp)
    at_drive = rate_loop == 'drive'
    plant = Plant(bm, rigid_parallelogram=rigid_parallelogram, mass_scale=plant_mass_scale,
                  drives=bank if at_drive else None)
    ratio = control_dt / plant.timestep
    n_sub = int(round(ratio))
    if n_sub < 1 or abs(ratio - n_sub) > 1e-9:
        raise ValueError(f'control_dt {control_dt} must be a multiple of the plant timestep '
                         f'{plant.timestep}')
    d_ratio = sensor_delay / plant.timestep
    n_delay = int(round(d_ratio))
    if abs(d_ratio - n_delay) > 1e-6:
        raise ValueError(f'sensor_delay {sensor_delay} must be a multiple of the plant timestep '
                         f'{plant.timestep}')
    fg = FunctionGenerators(syn, t0)
    period_ns = int(round(control_dt * 1e9))
    knots = None
    if program_knots > 0.0:
        if t0 != 0.0 or load_estimate:
            raise ValueError('program_knots plays the nominal program from t0 = 0, without a '
                             'load estimate')
        knots = KnotProgram(syn, int(round(program_knots * 1e9)), duration, bank)
    ff = LoadFeedforward(syn, t0)
    F0, _ = ff.loads(0.0)
    servos = None if at_drive else [
        PneumaticServo(sp[j], torque0=F0[j] if torque0 == 'loads' else 0.0) for j in range(_N8)]
    plant.reset_from_synergy(syn, t0)
    if at_drive and torque0 == 'zero':
        plant.drives.reset(np.zeros(_N8))
    kp, limit = [float(p.kp) for p in sp], load_limits().max_torque   # as the servo nodes
    gyro_c = GyroCompensation(syn, comp_params)
    trans_c = TransducerCompensation(syn, bm, comp_params) \
        if compensation in ('transducer', 'auto') else None
    threshold = gyro_c.p.threshold
    monitor = None
    if engage_margin is not None:
        from ..blocks.margin import MarginMonitor
        monitor = MarginMonitor(syn, bm)
    scale = 1.0
    estimator = LoadEstimator(syn, bm, load_estimate) if load_estimate > 0.0 else None
    td = bm.params.transducers
    pushes = sorted([push] if isinstance(push, Push) else list(push or ()), key=lambda p: p.t)
    N = int(round(duration / control_dt))
    rec = {k: np.full((N, w), np.nan) for k, w in
           (('q', 8), ('dq', 8), ('q_ref', 8), ('torques', 8), ('dM', 8), ('zmp', 3),
            ('zmp_ref', 3), ('forces', 6), ('base_pos', 3), ('base_quat', 4), ('tipping', 2))}
    rec['t'] = np.arange(N) * control_dt
    rec['anchor'] = np.zeros(N, dtype=int)
    rec['path'] = np.zeros(N, dtype=int)
    rec['load_scale'] = np.ones(N)
    rec['margin'] = np.full(N, np.nan)
    rec['late'] = np.zeros(N, dtype=bool)
    rng = np.random.default_rng(seed)

    def command(tt, r=None, dr=None):
        """Return the servos' command u = phi_j + K_j at ``tt`` (r, dr: the program there)."""
        if knots is not None:       # as the graph's servos: plain floats, windows' interpolant
            return knots.command(tt, feedforward)
        if r is None:
            r, dr = fg(tt), fg(tt, 1)
        return r + (ff.equivalent_input(tt, dr, sp, scale) if feedforward else np.zeros(_N8))
    previous = None             # late_share: (demands, rates) of the previous tick
    t_fall = math.nan
    n_done = N
    # sensor readings at every physics step of the last n_delay steps (oldest first)
    past: deque = deque(maxlen=n_delay + 1)
    if n_delay:
        past.append(_read_sensors(plant))           # the state before t = 0: the initial one
    for k in range(N):
        t = k * period_ns / 1e9 if knots is not None else k * control_dt
        while pushes and pushes[0].t <= t + 1e-12:
            p = pushes.pop(0)
            plant.push(p.body, p.force, p.duration)
        now = _read_sensors(plant)
        if n_delay == 0:
            past.append(now)
        q, dq, forces, gyro, quat, _, _ = past[0]          # sensor_delay old
        ref, dref = fg(t), fg(t, 1)
        anchor = fg.anchor(t)
        ka = SIDES.index(anchor)
        t_abs = t0 + t
        i = fg.sample(t)
        xi, _ = gyro_c.tipping(anchor, q, dq, gyro, quat)
        path = compensation
        if monitor is not None:
            mu = monitor.reading(t_abs, q, dq, gyro, quat, forces, threshold).smallest
            rec['margin'][k] = mu
            if mu >= engage_margin:
                path = 'none'               # inside the region: the block stays disengaged
        if path == 'auto':
            path = 'transducer' if all_loaded(forces[3 * ka:3 * ka + 3], threshold) else 'gyro'
        if path == 'gyro':
            dM = gyro_c.moments(t_abs, anchor, q, dq, gyro, quat, fg, t)
        elif path == 'transducer':
            dM = trans_c.moments(t_abs, i, anchor, forces)
            if not np.any(dM):
                path = 'none'
        else:
            dM = np.zeros(_N8)
            path = 'none'
        if estimator is not None:   # the transducers' total against the planned force
            scale = estimator.update(t_abs, float(np.sum(forces)), control_dt)
        u = command(t, ref, dref)
        ref_fb = ref
        if program_at_reading and sensor_delay > 0.0:   # the error at the reading's time
            ref_fb = fg(t - sensor_delay)
            u = u - ref + ref_fb
        if stance_gain != 1.0:      # the ankles stiffer on a loaded foot (feedback part only)
            w = load_shares(forces)
            u = np.array(u, dtype=float)     # a fresh array (program_knots gives a list)
            u[_ANKLES] += stance_command(stance_gain, ref_fb[_ANKLES] - q[_ANKLES], w)
        if at_drive:                # the position channel; the drives close the rate loop
            tq = np.array([valve_demand(kp[j], float(u[j]), float(q[j]), float(dM[j]), limit)
                           for j in range(_N8)])
            if late_share:          # the servos' rates, then the tick drawn late or not
                u1 = command(t + control_dt)
                rates = [demand_rate(kp[j], float(u[j]), float(u1[j]), control_dt,
                                     float(dq[j])) for j in range(_N8)]
                fresh = (tq, rates)
                if previous is not None and rng.random() < late_share:
                    rec['late'][k] = True
                    d0, r0 = previous
                    tq = d0 if command_hold == 'zero_order' else np.array(
                        [held_demand(d0[j], r0[j], control_dt, limit=limit)
                         for j in range(_N8)])
                previous = fresh
        else:
            tq = np.array([servos[j].step(control_dt, float(u[j]), float(q[j]),
                                          float(dq[j]), float(dM[j])) for j in range(_N8)])
        q, dq, forces, _, _, pads, soles = now
        sole, R = soles[anchor]
        pos, bq = plant.base_pose()
        rec['q'][k], rec['dq'][k], rec['q_ref'][k] = q, dq, ref
        rec['torques'][k] = plant.torques if at_drive else tq
        rec['dM'][k], rec['forces'][k] = dM, forces
        rec['zmp'][k] = plant.zmp(forces)
        rec['zmp_ref'][k] = _footprint_law(syn.zmp[i] - syn.anchor_pos[i],
                                           int(syn.contact[i, 0]), pads[3 * ka:3 * ka + 3],
                                           sole, R, td.d1, td.d2)
        rec['base_pos'][k], rec['base_quat'][k] = pos, bq
        rec['anchor'][k] = ka
        rec['path'][k] = PATHS.index(path)
        rec['load_scale'][k] = scale
        rec['tipping'][k] = xi
        if plant.fallen():
            t_fall = t
            if stop_on_fall:
                n_done = k + 1
                break
        if n_delay == 0:
            plant.step(tq, n_sub)
        else:
            for _ in range(n_sub):
                plant.step(tq, 1)
                past.append(_read_sensors(plant))
    out = {k: (v[:n_done] if isinstance(v, np.ndarray) else v) for k, v in rec.items()}
    out.update(fallen=not math.isnan(t_fall), t_fall=t_fall, control_dt=control_dt,
               servo_params=sp, duration=duration)
    return out


def summarize(res: dict, settle: float = 0.0, threshold: float = LOAD_THRESHOLD) -> dict:
    """Return the figures of one run: walking time, tracking, CoP by measured contact, heading.

    Ticks are classified by MEASURED contact (the transducer forces, not the program's phase):
    a foot is in contact when its three pads carry at least 1 N together; single support when
    exactly one foot is, double support when both are, no support when neither is.

    * ``walked_s``: time upright (the fall time, or the run's duration);
    * ``rms_deg`` (8,) and ``rms_all_deg``: RMS of ``q - q_ref`` over the run after ``settle``;
    * ``cop_err_median_m``, ``cop_err_p95_m``: horizontal distance of the measured centre of
      pressure from the ZMP law (placed at the programmed anchor's footprint) over the ticks of
      measured single support; ``cop_err_rms_m`` over every supported tick (``zmp_err_rms_m``
      is the same figure, kept for older callers);
    * ``no_force_ticks`` and ``flight_frac``: ticks (and their share) without ground force;
    * ``support_share``: shares of single, double and no support;
    * ``stance_mismatch_frac``: share of measured single support standing on the foot the
      program does not have as anchor (early or late contact);
    * ``transducer_valid_frac``: share of measured single support in which all three pads of
      the stance foot carry at least ``threshold`` N (the transducer method's condition);
      ``tipping_frac``: share of measured single support in which some pad of it is unloaded;
    * ``path_share``: shares of the ticks on which each compensation path acted (PATHS);
    * ``heading_deg``: the pelvis yaw at the end; ``distance_m``: pelvis travel along x.
    """
    t = res['t']
    sel = t >= settle
    e = (res['q'] - res['q_ref'])[sel]
    rms = np.degrees(np.sqrt(np.mean(e ** 2, axis=0))) if len(e) else np.full(8, np.nan)
    z, zr = res['zmp'][sel], res['zmp_ref'][sel]
    a = res['anchor'][sel]
    ms = measured_support(res['forces'][sel], threshold=threshold)
    single, double, none, stance, pads = (ms[k] for k in ('single', 'double', 'none', 'stance',
                                                          'pads'))
    err = np.hypot(*(z[:, :2] - zr[:, :2]).T)
    ok = np.isfinite(err)
    ss = single & ok
    n_ss = max(1, int(np.sum(single)))
    walked = res['t_fall'] if res['fallen'] else res['duration']
    path = res.get('path', np.zeros(len(t), dtype=int))[sel]
    q = res['base_quat'][-1]
    heading = math.degrees(2.0 * math.atan2(q[3], q[0])) if len(t) else math.nan

    def pct(x, p):
        return float(np.percentile(x, p)) if len(x) else math.nan

    rms_cop = float(np.sqrt(np.mean(err[ok] ** 2))) if ok.any() else math.nan
    return {'walked_s': float(walked), 'fallen': bool(res['fallen']),
            'rms_deg': rms, 'rms_all_deg': float(np.sqrt(np.mean(rms ** 2))),
            'cop_err_median_m': pct(err[ss], 50), 'cop_err_p95_m': pct(err[ss], 95),
            'cop_err_rms_m': rms_cop, 'zmp_err_rms_m': rms_cop,
            'no_force_ticks': int(np.sum(none)), 'flight_frac': float(np.mean(none)),
            'support_share': {'single': float(np.mean(single)), 'double': float(np.mean(double)),
                              'none': float(np.mean(none))},
            'stance_mismatch_frac': float(np.sum(single & (stance != a)) / n_ss),
            'transducer_valid_frac': float(np.sum(ms['valid']) / n_ss),
            'tipping_frac': float(np.sum(single & np.any(pads < 1.0, axis=1)) / n_ss),
            'path_share': {nm: float(np.mean(path == k)) for k, nm in enumerate(PATHS)},
            'heading_deg': heading,
            'distance_m': float(res['base_pos'][-1, 0] - res['base_pos'][0, 0])}
