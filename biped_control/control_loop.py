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
    * function generators: ``phi_j(t)`` = :meth:`biped_control.synergy.Synergy.evaluate`, the
      Fourier series of the synergy, periodic in T (:class:`FunctionGenerators`).  The 8
      coordinates are internal (joint angles), so the program repeats exactly every period
      while the biped walks on.
    * "proper signal generator": the equivalent input ``K_j(t)`` of the nominal servo loads
      ``F_Lj(t)`` (:class:`LoadFeedforward`, :func:`biped_control.servo.equivalent_input`),
      superimposed on ``phi_j(t)``.
    * phi_j servos: one :class:`biped_control.servo.PneumaticServo` per drive (six leg joints,
      psi, theta), position command ``u = phi_j + K_j``, compensating moment ``dM_j`` added to
      the valve demand; gains from :meth:`ServoParams.from_bandwidth` with the drive's reflected
      inertia (the diagonal of A of eq. 28, :func:`reflected_inertia`).
    * the plant: :class:`biped_control.plant.Plant` (MuJoCo).
    * the compensating block (optional): :class:`GyroCompensation` (eqs. 19-30 with the
      external angles measured by the gyroscope and the joint transducers) or
      :class:`TransducerCompensation` (eqs. 35-39 with the pad forces, then eq. 30).

Timing
    One control tick every ``control_dt`` (default 2 ms, a multiple of the plant's 1 ms step).
    At tick k (``t_k = k control_dt``): read the sensors, evaluate the programs at ``t0 + t_k``,
    compute ``dM``, advance each servo by ``control_dt`` (its torque at the end of the interval,
    :meth:`PneumaticServo.step`), and hold those torques over the ``control_dt / timestep``
    physics steps (zero-order hold).  Everything is deterministic.

:func:`run` returns the recorded arrays; :func:`summarize` the figures the experiment reports
(how long the biped walks, RMS tracking error, ZMP against the law, foot tipping).

Servo gains (found with this loop on the level gait, S = 1, T = 1 s; see the defaults)
    * The reflected inertia of a leg drive alternates between stance and swing (ankle 65 vs
      0.008 kg m^2, knee 27 vs 0.36, hip 8.6 vs 2.2).  With ``kp = J w^2``, ``kd = 2 zeta J w``
      for the *mean* J, the swing-foot loop has ``kd / J_swing = 2 10^5 /s``; sampled every
      2 ms (zero-order hold, 30 ms lag) its spectral radius per tick is 11 at 2.5 Hz and 25 at
      5 Hz: the swing ankle oscillates and the biped falls within 1-1.5 s whatever else is
      done.  The *geometric* mean of A[j, j] over the period (ankle 0.71, knee 3.1, hip
      4.4 kg m^2) keeps every loop stable at 2 ms (:func:`reflected_inertia`).
    * The stance ankle and the frontal drive set the centre of pressure: its offset from the
      ankle is their torque over the vertical force.  The support triangle of the three pads
      is only +-6.5 mm wide at the ZMP law's heel-strike point (x = -0.06 m from N) and
      +-18 mm at N, so a torque error of 4-10 N m rolls the foot onto an edge.  At 5 Hz the
      frontal drive (J = 36 kg m^2) has ``kp = 3.5 10^4 N m/rad``: 0.02 deg of theta error is
      12 N m.  A soft frontal servo (1 Hz, ``kp = 1.4 10^3``) relying on K_j for the nominal
      frontal load is what lets the gait last: the "reasonable gain servo" of Fig. 18.
    * The whole loop has no delay margin: one tick (2 ms, or 1 ms at ``control_dt = 1 ms``)
      between the sensor reading and the torque destabilizes the swing ankle (spectral radius
      1.25 per tick) and the biped falls within a second (``sensor_delay``).  A node graph
      must therefore step the plant only after the torques computed from its latest state
      have arrived (lockstep), which is what :func:`run` does.

The compensating block (same experiment, 5 start phases, 10 s each)
    Eqs. 19-30 with the measured beta (mode 'gyro', ``deviations='both'``) and weak weights
    (the defaults, ``w = 0.5 Hz``: ``B^-1 d(beta'') = -(9.0 e + 4.8 e')``, so that
    ``dM = -A(t) (9.0 e + 4.8 e')``, an inertia-weighted PD with the support-phase inertia)
    lower the RMS joint error (0.42 vs 0.59 deg) and the ZMP error (5.4 vs 7.4 cm) and remove
    the short flight phases.  Stronger weights shorten the walk (``c0 = 25 s^-2``: 8.8 s on
    average; ``w = 2 Hz``: about 1 s).  Fed with the foot tipping alone
    (``deviations='tipping'``) eq. 30 turns xi into ankle torques ``A[:, 8:] xi''`` (the
    ankle entry of ``A[:, 8]`` is 71 kg m^2) of up to hundreds of N m, far beyond the few N m
    the support triangle can take; with either sign the biped falls within 0.3-2.5 s: xi has
    no drive (eq. 27) and the moments of eq. 30 do not produce the demanded xi''.  The
    transducer method (eqs. 35-39) is valid only while the three pads of the anchor are
    loaded, about a third of single support here, and shortens the walk (3.5 s on average).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
import math
from typing import Sequence

import numpy as np

from .compensation import Compensator
from .model import BipedModel, COORDS, SIDES
from .plant import Plant
from .program import (default_tau_max, LoadProgram, make_servo_params,  # noqa: F401
                      reflected_inertia)
from .servo import equivalent_input, PneumaticServo, ServoParams
from .synergy import Synergy
from .transducer import acceleration_sensitivities, all_loaded, solve_increments

#: Compensation modes of :func:`run`.
COMPENSATION_MODES = ('none', 'gyro', 'transducer')
_N8 = len(COORDS)
#: Row of EXTERNAL_ANGLES with the trunk's absolute pitch (eq. 25: B[4] phi* = psi_abs).
_TRUNK_ROW = 4


def _periodic_interp(X: np.ndarray, T: float, t: float) -> np.ndarray:
    """Return X (n, ...) sampled uniformly on [0, T) linearly interpolated at t, periodically."""
    n = X.shape[0]
    u = (t % T) / T * n
    i = int(u)
    w = u - i
    return (1.0 - w) * X[i % n] + w * X[(i + 1) % n]


class FunctionGenerators:
    """The 8 function generators of Fig. 18: phi_j(t) and its derivatives, periodic in T."""

    def __init__(self, syn: Synergy, t0: float = 0.0):
        """Bind to the synergy; ``t0`` is the program phase at loop time 0."""
        self.syn, self.t0, self.T = syn, float(t0), syn.period

    def __call__(self, t: float, nu: int = 0) -> np.ndarray:
        """Return phi(t0 + t) (or its nu-th derivative) for the 8 coordinates (COORDS)."""
        return np.asarray(self.syn.evaluate(self.t0 + t, nu=nu), dtype=float)

    def phase(self, t: float) -> float:
        """Return the program phase in [0, T)."""
        return (self.t0 + t) % self.T

    def sample(self, t: float) -> int:
        """Return the index of the synergy sample at or before the phase of ``t``."""
        n = len(self.syn.t)
        return min(int(self.phase(t) / self.T * n), n - 1)

    def anchor(self, t: float) -> str:
        """Return the programmed anchor foot ('l' or 'r') at ``t``."""
        return 'lr'[int(self.syn.anchor[self.sample(t)])]


class LoadFeedforward:
    """The signal generator of Fig. 18: F_Lj(t) -> K_j(t) (servo.equivalent_input).

    The loads and their rates come from :class:`biped_control.program.LoadProgram` (linear,
    periodic), as in the load_feedforward node.
    """

    def __init__(self, syn: Synergy, t0: float = 0.0):
        """Bind to the synergy's load program."""
        self.syn, self.t0, self.T = syn, float(t0), syn.period
        self.program = LoadProgram(syn)

    def loads(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Return (F_L, F_L') [N m, N m/s] at loop time ``t`` (COORDS)."""
        return self.program.at(self.t0 + t)

    def equivalent_input(self, t: float, dphi_ref: np.ndarray,
                         params: Sequence[ServoParams]) -> np.ndarray:
        """Return K_j(t) [rad] of the 8 drives: ``(F_L + tau_a F_L' + kd phi_j') / kp``."""
        F, dF = self.loads(t)
        return np.array([float(equivalent_input(F[j], dF[j], 0.0, dphi_ref[j], params[j])[0])
                         for j in range(_N8)])


@dataclass(frozen=True)
class CompensationParams:
    """Weights of eq. 19, the interval tau of eq. 21 and a gain on the resulting moments.

    ``c0 = w^2``, ``c1 = 2 zeta w``, ``c2 = 1`` with the defaults (``w = 2 pi 0.5 Hz``,
    ``zeta = 0.8``): the deviation decays like a second-order system of about ``w`` (derived
    in biped_control.compensation).
    ``deviations`` selects what enters the measured beta of eq. 25: ``'both'`` (eq. 25 as
    written: the measured joint angles and the anchor foot's tipping xi_s, xi_f from the
    gyroscope), ``'tipping'`` (the programmed joint angles and the measured xi: only the part
    of the external deviation the internal coordinates do not explain) or ``'internal'`` (the
    measured joint angles with xi = 0: then ``B^-1 d(beta'')`` is eq. 24 applied to the
    internal errors and ``dM = A d(phi'')`` is an inertia-weighted correction of the internal
    synergy with the support-phase inertia matrix A(t), the paper's "correction of the
    locomotion system inertiality").
    ``gain`` scales dM (1 = eq. 30 as derived; 0 switches the block off).
    ``taylor_nominal`` takes the ideal synergy at t2 from eqs. 21-22 too
    (``beta°(t2) = beta°(t1) + beta°'(t1) tau``, ``beta°'(t2) = beta°'(t1) + beta°''(t1) tau``,
    ``beta°''(t2) = beta°''(t1)``), so that dM vanishes exactly on the ideal synergy; with the
    exact ``beta°(t2)`` the truncation of eq. 21 leaves a bias ``A B^-1 c2 (beta°''(t2) -
    beta°''(t1)) / (c1 tau + c2)`` that reaches 190 N m at heel strike.
    """

    c0: float = (2 * math.pi * 0.5) ** 2
    c1: float = 2 * 0.8 * (2 * math.pi * 0.5)
    c2: float = 1.0
    tau: float = 0.02
    deviations: str = 'both'
    gain: float = 1.0
    taylor_nominal: bool = True
    threshold: float = 10.0     #: N, pad load below which the transducer method is off


class GyroCompensation:
    """The compensating block with the gyroscope: eqs. 19-30 (biped_control.compensation).

    Measured external angles (eq. 25): ``beta = B_a phi*`` with ``phi* = (phi, xi_s, xi_f)``,
    the measured joint angles ``phi`` and the anchor foot's tipping ``xi`` derived from the IMU:
    the trunk's absolute pitch is ``B_a[4] phi*`` (it contains ``+xi_s``), so
    ``xi_s = pitch_trunk - B_a[4, :8] phi``; the parallelogram keeps the pelvis parallel to the
    anchor foot in the frontal plane, so ``xi_f = roll_trunk``; the rates likewise from the
    gyro (world angular velocity ``R omega_site``).  The ideal synergy is
    ``beta° = B_a phi°`` (``xi = 0``).  Then eq. 24 gives beta''(t1) and
    ``dM = A(t) B_a^-1 (beta''(t1) - beta°''(t1))`` (eq. 30 as corrected in compensation.py),
    with A(t) interpolated along the synergy.
    """

    def __init__(self, syn: Synergy, params: CompensationParams | None = None):
        """Build one :class:`Compensator` per anchor foot."""
        self.syn = syn
        self.p = params if params is not None else CompensationParams()
        self.T = syn.period
        A = np.asarray(syn.A, dtype=float)
        self.B = {sd: np.asarray(syn.B[k], dtype=float) for k, sd in enumerate(SIDES)}
        self._A = A
        self.comp = {sd: Compensator(self.p.c0, self.p.c1, self.p.c2, self.p.tau, self.A,
                                     self.B[sd]) for sd in SIDES}

    def A(self, t: float) -> np.ndarray:
        """Return the sensitivity matrix (8 x 10, eq. 28) along the synergy at phase ``t``."""
        return _periodic_interp(self._A, self.T, t)

    def tipping(self, anchor: str, q: np.ndarray, dq: np.ndarray, gyro: np.ndarray,
                quat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Return ((xi_s, xi_f), rates) of the anchor foot from the IMU and the joints."""
        R = _quat_to_mat(quat)
        pitch = math.atan2(R[0, 2], R[2, 2])
        roll = math.atan2(-R[1, 2], R[2, 2])
        w = R @ np.asarray(gyro, dtype=float)
        row = self.B[anchor][_TRUNK_ROW, :_N8]
        xi = np.array([pitch - row @ q, roll])
        dxi = np.array([w[1] - row @ dq, w[0]])
        return xi, dxi

    def moments(self, t_abs: float, anchor: str, q: np.ndarray, dq: np.ndarray,
                gyro: np.ndarray, quat: np.ndarray, fg: FunctionGenerators,
                t_loop: float) -> np.ndarray:
        """Return dM (8,) at loop time ``t_loop`` (program phase ``t_abs``)."""
        p = self.p
        B = self.B[anchor]
        if p.deviations not in ('both', 'tipping', 'internal'):
            raise ValueError(f"deviations must be 'both', 'tipping' or 'internal', got "
                             f"{p.deviations!r}")
        xi, dxi = self.tipping(anchor, q, dq, gyro, quat)
        if p.deviations == 'internal':
            xi, dxi = np.zeros(2), np.zeros(2)
        ph = [fg(t_loop, nu) for nu in (0, 1, 2)]
        if p.taylor_nominal:       # eqs. 21-22 applied to the ideal synergy as well
            ph2 = [ph[0] + ph[1] * p.tau, ph[1] + ph[2] * p.tau, ph[2]]
        else:
            ph2 = [fg(t_loop + p.tau, nu) for nu in (0, 1, 2)]
        qq, dqq = (ph[0], ph[1]) if p.deviations == 'tipping' else (q, dq)
        beta = B @ np.concatenate([qq, xi])
        dbeta = B[:, :_N8] @ dqq + B[:, _N8:] @ dxi
        nom2 = [B[:, :_N8] @ v for v in ph2]
        dM = self.comp[anchor].moments(beta, dbeta, nom2[0], nom2[1], nom2[2], t=t_abs,
                                       ddbeta_nom_t1=B[:, :_N8] @ ph[2])
        return p.gain * dM


class TransducerCompensation:
    """The pressure-feedback block of Fig. 18: eqs. 35-39, then eq. 30 (two increment types).

    The moment increments ``(dM_x, dM_y)`` are the moments of the measured vertical pad forces
    about the nominal ZMP: eq. 35 with the reference point moved to the ZMP law, whose nominal
    moments vanish (as in :func:`biped_control.transducer.increments`), written with the
    measured pad positions ``M_x = sum (y_k - p_y) F_k``, ``M_y = -sum (x_k - p_x) F_k``; the
    ZMP ``p`` is placed relative to
    the measured sole point N of the anchor foot as the synergy places it relative to
    ``anchor_pos``; both feet's pads count, so double support is included.  Eqs. 38-39 (Delta_1
    corrected, :func:`biped_control.transducer.solve_increments`) with the partial derivatives
    precomputed along the synergy (:func:`acceleration_sensitivities` about the nominal ZMP)
    give ``(dpsi'', dtheta'')``, and :meth:`Compensator.moments_from_increments` the moments
    that cancel them (``gain = -1`` of that method, times ``params.gain``).  Valid only while
    all three pads of the anchor foot are loaded (text after eq. 39); otherwise dM = 0.
    """

    def __init__(self, syn: Synergy, bm: BipedModel, params: CompensationParams | None = None):
        """Precompute the 2 x 2 matrices of eq. 39 at every synergy sample."""
        from .zmp import ZmpDynamics
        self.syn, self.bm = syn, bm
        self.p = params if params is not None else CompensationParams()
        self.T = syn.period
        zd = ZmpDynamics(bm)
        n = len(syn.t)
        self.coeffs = np.zeros((n, 2, 2))
        for i in range(n):
            side = 'lr'[int(syn.anchor[i])]
            s = acceleration_sensitivities(zd, syn.phi[i], syn.dphi[i], side, syn.anchor_pos[i],
                                           p=syn.zmp[i])
            self.coeffs[i] = s.coefficients()
        self.zmp_rel = np.asarray(syn.zmp, float) - np.asarray(syn.anchor_pos, float)
        self.gyro = GyroCompensation(syn, self.p)      # for A(t), B and the Compensators

    def increments(self, i: int, forces: np.ndarray, pads: np.ndarray, sole: np.ndarray,
                   R: np.ndarray) -> tuple[float, float]:
        """Return (dM_x, dM_y) [N m] about the nominal ZMP of sample ``i`` (eq. 35)."""
        p = sole + R @ self.zmp_rel[i]
        dx = pads[:, 0] - p[0]
        dy = pads[:, 1] - p[1]
        return float(dy @ forces), float(-(dx @ forces))

    def moments(self, t_abs: float, i: int, anchor: str, forces: np.ndarray,
                pads: np.ndarray, sole: np.ndarray, R: np.ndarray) -> np.ndarray:
        """Return dM (8,) from the six pad forces, or zeros when a pad of the anchor unloads."""
        k = SIDES.index(anchor)
        if not all_loaded(forces[3 * k:3 * k + 3], self.p.threshold):
            return np.zeros(_N8)
        dMx, dMy = self.increments(i, forces, pads, sole, R)
        ddpsi, ddtheta = solve_increments(dMx, dMy, self.coeffs[i])
        comp = self.gyro.comp[anchor]
        return self.p.gain * comp.moments_from_increments(float(ddpsi), float(ddtheta),
                                                          t=t_abs, gain=-1.0)


def _read_sensors(plant: Plant) -> tuple:
    """Return one reading of every sensor the control computer uses."""
    q, dq = plant.joint_state()
    gyro, _, quat = plant.imu()
    return (q, dq, plant.transducer_forces(), gyro, quat, plant.pad_positions(),
            {sd: plant.sole_pose(sd) for sd in SIDES})


def _quat_to_mat(q: np.ndarray) -> np.ndarray:
    """Return the rotation matrix of a unit quaternion (w, x, y, z)."""
    w, x, y, z = (float(v) for v in q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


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
        bandwidth_hz: float = 5.0, frontal_bandwidth_hz: float | None = 1.0,
        inertia: str | Sequence[float] = 'geometric',
        comp_params: CompensationParams | None = None, t0: float = 0.0,
        stop_on_fall: bool = True, rigid_parallelogram: bool = True,
        torque0: str = 'loads', sensor_delay: int = 0) -> dict:
    """Run the loop of Fig. 18 for ``duration`` seconds of simulated time; return the record.

    ``feedforward`` switches the signal generator (``K_j = 0`` when off, at the same gains).
    ``compensation`` is one of :data:`COMPENSATION_MODES` (weights ``comp_params``).
    ``servo_params`` (8, COORDS) default to :func:`make_servo_params` with ``bandwidth_hz``,
    ``frontal_bandwidth_hz`` and ``inertia``.  The plant starts in the synergy's state at phase
    ``t0`` (:meth:`Plant.reset_from_synergy`); the servos start at the nominal loads
    (``torque0='loads'``, the state they would be in on the program) or at zero (``'zero'``).
    ``rigid_parallelogram`` is passed to :class:`Plant`; ``push`` (one or several
    :class:`Push`) perturbs the plant.  With ``stop_on_fall`` the run ends at the first tick
    where :meth:`Plant.fallen` holds.  ``sensor_delay`` (ticks) feeds the servos and the
    compensator with sensor readings that old (a transport delay such as a message hop of the
    node graph; 0: the reading of the same tick, i.e. lockstep).

    Returns a dict of arrays over the ticks: ``t`` (N,), ``q``, ``dq``, ``q_ref``, ``torques``,
    ``dM`` (N, 8), ``zmp`` (measured CoP, N x 3, NaN without support), ``zmp_ref`` (the law
    placed at the measured anchor foot), ``forces`` (N, 6), ``base_pos`` (N, 3), ``base_quat``
    (N, 4), ``anchor`` (N,) 0/1, ``tipping`` (N, 2: xi_s, xi_f of the anchor foot); scalars
    ``fallen`` (bool), ``t_fall`` (s, NaN if upright), ``control_dt``; and ``servo_params``.
    """
    if compensation not in COMPENSATION_MODES:
        raise ValueError(f'compensation must be one of {COMPENSATION_MODES}, got '
                         f'{compensation!r}')
    if sensor_delay < 0:
        raise ValueError(f'sensor_delay must be >= 0 ticks, got {sensor_delay}')
    if torque0 not in ('loads', 'zero'):
        raise ValueError(f"torque0 must be 'loads' or 'zero', got {torque0!r}")
    bm = bm if bm is not None else BipedModel()
    plant = Plant(bm, rigid_parallelogram=rigid_parallelogram)
    ratio = control_dt / plant.timestep
    n_sub = int(round(ratio))
    if n_sub < 1 or abs(ratio - n_sub) > 1e-9:
        raise ValueError(f'control_dt {control_dt} must be a multiple of the plant timestep '
                         f'{plant.timestep}')
    sp = list(servo_params) if servo_params is not None else \
        make_servo_params(syn, bandwidth_hz, frontal_bandwidth_hz, inertia=inertia)
    if len(sp) != _N8:
        raise ValueError(f'need {_N8} servo parameter sets, got {len(sp)}')
    fg = FunctionGenerators(syn, t0)
    ff = LoadFeedforward(syn, t0)
    F0, _ = ff.loads(0.0)
    servos = [PneumaticServo(sp[j], torque0=F0[j] if torque0 == 'loads' else 0.0)
              for j in range(_N8)]
    plant.reset_from_synergy(syn, t0)
    gyro_c = GyroCompensation(syn, comp_params)
    trans_c = TransducerCompensation(syn, bm, comp_params) if compensation == 'transducer' \
        else None
    pushes = sorted([push] if isinstance(push, Push) else list(push or ()), key=lambda p: p.t)
    N = int(round(duration / control_dt))
    rec = {k: np.full((N, w), np.nan) for k, w in
           (('q', 8), ('dq', 8), ('q_ref', 8), ('torques', 8), ('dM', 8), ('zmp', 3),
            ('zmp_ref', 3), ('forces', 6), ('base_pos', 3), ('base_quat', 4), ('tipping', 2))}
    rec['t'] = np.arange(N) * control_dt
    rec['anchor'] = np.zeros(N, dtype=int)
    t_fall = math.nan
    n_done = N
    past: deque = deque(maxlen=sensor_delay + 1)
    for k in range(N):
        t = k * control_dt
        while pushes and pushes[0].t <= t + 1e-12:
            p = pushes.pop(0)
            plant.push(p.body, p.force, p.duration)
        now = _read_sensors(plant)
        past.append(now)
        q, dq, forces, gyro, quat, pads, soles = past[0]    # sensor_delay ticks old
        ref, dref = fg(t), fg(t, 1)
        anchor = fg.anchor(t)
        t_abs = t0 + t
        i = fg.sample(t)
        sole, R = soles[anchor]
        xi, _ = gyro_c.tipping(anchor, q, dq, gyro, quat)
        if compensation == 'gyro':
            dM = gyro_c.moments(t_abs, anchor, q, dq, gyro, quat, fg, t)
        elif compensation == 'transducer':
            dM = trans_c.moments(t_abs, i, anchor, forces, pads, sole, R)
        else:
            dM = np.zeros(_N8)
        K = ff.equivalent_input(t, dref, sp) if feedforward else np.zeros(_N8)
        tq = np.array([servos[j].step(control_dt, ref[j] + K[j], q[j], dq[j], dM[j])
                       for j in range(_N8)])
        q, dq, forces, _, _, _, soles = now
        sole, R = soles[anchor]
        pos, bq = plant.base_pose()
        rec['q'][k], rec['dq'][k], rec['q_ref'][k] = q, dq, ref
        rec['torques'][k], rec['dM'][k], rec['forces'][k] = tq, dM, forces
        rec['zmp'][k] = plant.zmp(forces)
        rec['zmp_ref'][k] = sole + R @ (syn.zmp[i] - syn.anchor_pos[i])
        rec['base_pos'][k], rec['base_quat'][k] = pos, bq
        rec['anchor'][k] = SIDES.index(anchor)
        rec['tipping'][k] = xi
        if plant.fallen():
            t_fall = t
            if stop_on_fall:
                n_done = k + 1
                break
        plant.step(tq, n_sub)
    out = {k: (v[:n_done] if isinstance(v, np.ndarray) else v) for k, v in rec.items()}
    out.update(fallen=not math.isnan(t_fall), t_fall=t_fall, control_dt=control_dt,
               servo_params=sp, duration=duration)
    return out


def summarize(res: dict, settle: float = 0.0) -> dict:
    """Return the figures of one run: walking time, RMS tracking error, ZMP, tipping.

    * ``walked_s``: time upright (the fall time, or the run's duration);
    * ``rms_deg`` (8,) and ``rms_all_deg``: RMS of ``q - q_ref`` over the run after ``settle``;
    * ``zmp_err_rms_m``: RMS horizontal distance of the measured CoP from the law (ticks with
      support); ``flight_frac``: share of ticks with no loaded pad;
    * ``tipping_frac``: share of single-support ticks in which a pad of the anchor foot is
      unloaded, i.e. the CoP (always inside the polygon of the loaded pads) has reached the
      edge of the foot's support triangle and the foot rolls on it;
    * ``distance_m``: pelvis travel along x.
    """
    t = res['t']
    sel = t >= settle
    e = (res['q'] - res['q_ref'])[sel]
    rms = np.degrees(np.sqrt(np.mean(e ** 2, axis=0))) if len(e) else np.full(8, np.nan)
    z, zr = res['zmp'][sel], res['zmp_ref'][sel]
    ok = np.isfinite(z[:, 0])
    zerr = float(np.sqrt(np.mean(np.sum((z[ok, :2] - zr[ok, :2]) ** 2, axis=1)))) \
        if ok.any() else math.nan
    f = res['forces'][sel]
    a = res['anchor'][sel]
    own = f.reshape(-1, 2, 3)[np.arange(len(a)), a]
    other = f.reshape(-1, 2, 3)[np.arange(len(a)), 1 - a]
    single = other.sum(axis=1) < 1.0
    tip = np.any(own < 1.0, axis=1) & single & (own.sum(axis=1) > 1.0)
    walked = res['t_fall'] if res['fallen'] else res['duration']
    return {'walked_s': float(walked), 'fallen': bool(res['fallen']),
            'rms_deg': rms, 'rms_all_deg': float(np.sqrt(np.mean(rms ** 2))),
            'zmp_err_rms_m': zerr, 'flight_frac': float(np.mean(f.sum(axis=1) < 1.0)),
            'tipping_frac': float(np.sum(tip) / max(1, np.sum(single))),
            'distance_m': float(res['base_pos'][-1, 0] - res['base_pos'][0, 0])}
