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

Servo gains (found with this loop on the level gait, S = 1, T0 = 0.987 s; see the defaults)
    * The reflected inertia of a leg drive alternates between stance and swing (ankle 70 vs
      0.008 kg m^2, knee 27 vs 0.36, hip 8.6 vs 2.1).  With ``kp = J w^2``, ``kd = 2 zeta J w``
      for the *mean* J the swing-foot loop rings and the biped falls within 1-1.5 s; the
      *geometric* mean of A[j, j] over the period (:func:`reflected_inertia`) keeps every loop
      stable at 2 ms.  The default bandwidth is 6 Hz: at 5 Hz the stance ankle's stiffness
      (0.71 kg m^2 x (2 pi 5)^2 = 700 N m/rad) barely exceeds the body's toppling stiffness
      m g h (about 620 N m/rad) and the level gait falls within 8 s; at 6 Hz it walks 10
      minutes (docs/bench/closed_loop.md).  The frontal drive (J = 41 kg m^2) stays soft at
      1 Hz: the support triangle of the three pads is only about +-2 cm wide at N, so a few
      N m of frontal torque error rolls the foot onto an edge.
    * The loop has no delay margin: a sensor delay of 2 ms, or control at 200 Hz, makes the
      swing ankle (the geometric-mean gain on a 0.008 kg m^2 foot, a lightly damped mode at
      about 60 Hz behind the 30 ms pressure lag) oscillate and the biped falls within a second
      (``sensor_delay``; docs/bench/closed_loop.md).  A node graph must therefore step the
      plant only after the torques computed from its latest state have arrived (lock-step),
      which is what :func:`run` does.

The compensating block (docs/bench/closed_loop.md for the figures)
    * Eqs. 19-30 as printed, with the measured foot tipping in beta (``deviations='both'``),
      turn xi into ankle torques ``A[:, 8:] xi''`` (the ankle entry of ``A[:, 8]`` is
      71 kg m^2) of hundreds of N m, far beyond the few N m the support triangle takes; xi has
      no drive (eq. 27) and the moments of eq. 30 do not produce the demanded xi'': the level
      gait falls within about a second.  The default is what the drives can realize: the
      measured joint angles with xi = 0 (``'internal'``: an inertia-weighted PD with the
      support-phase inertia A(t)) at 0.3 of eq. 30's moments; it walks 10 minutes and lowers
      the RMS joint error from 0.15 to 0.10 deg, but turns the walker by 18 deg in that time
      and survives no larger pushes; the shipped graph runs the transducer path.
    * The transducer method (eqs. 35-39) is valid only while the three pads of the anchor are
      loaded; on the level gait that is about 30 % of the measured single support (the lateral
      margin of the pad triangle is small); ``'auto'`` takes it then and the gyro path
      otherwise, as the compensator node does.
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
from .transducer import (acceleration_sensitivities, all_loaded, LOAD_THRESHOLD,
                         measured_support, solve_increments)

#: Compensation modes of :func:`run` ('auto': the transducer path while the anchor foot's three
#: pads are loaded, the gyro path otherwise, as the compensator node does).
COMPENSATION_MODES = ('none', 'gyro', 'transducer', 'auto')
#: Codes of the compensation path that acted at a tick (``run(...)['path']``).
PATHS = ('none', 'gyro', 'transducer')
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
                         params: Sequence[ServoParams], scale: float = 1.0) -> np.ndarray:
        """Return K_j(t) [rad] of the 8 drives: ``(F_L + tau_a F_L' + kd phi_j') / kp``.

        ``scale`` multiplies the loads (the load estimate of :func:`run`).
        """
        F, dF = self.loads(t)
        F, dF = scale * F, scale * dF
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
    gyroscope; eq. 30 then asks the drives for a tipping acceleration no drive has, and the
    level gait falls within about a second, docs/equations.md), ``'tipping'`` (the programmed
    joint angles and the measured xi: only the part of the external deviation the internal
    coordinates do not explain) or ``'internal'`` (the
    measured joint angles with xi = 0: then ``B^-1 d(beta'')`` is eq. 24 applied to the
    internal errors and ``dM = A d(phi'')`` is an inertia-weighted correction of the internal
    synergy with the support-phase inertia matrix A(t), the paper's "correction of the
    locomotion system inertiality").
    ``gain`` scales dM (1 = eq. 30 as derived; 0 switches the block off).  The defaults,
    ``'internal'`` at 0.3 of eq. 30, are what the level gait walks with (docs/benchmarks.md).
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
    deviations: str = 'internal'
    gain: float = 0.3
    taylor_nominal: bool = True
    threshold: float = LOAD_THRESHOLD   #: N, pad load below which the transducer method is off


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


def _footprint_law(law_rel: np.ndarray, code: int, pads: np.ndarray, sole: np.ndarray,
                   R: np.ndarray, d1: float, d2: float) -> np.ndarray:
    """Return the world point of the ZMP law ``law_rel`` (relative to the anchor's footprint N).

    The footprint is the anchor foot's flat pose on the ground: its heading is the foot's yaw,
    its point N is placed from the contact the program prescribes (contact ``code``,
    :data:`biped_control.synergy.CONTACT_CODES`): the heel pad A (d1 behind N) while the foot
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
        bandwidth_hz: float = 6.0, frontal_bandwidth_hz: float | None = 1.0,
        inertia: str | Sequence[float] = 'geometric',
        comp_params: CompensationParams | None = None, t0: float = 0.0,
        stop_on_fall: bool = True, rigid_parallelogram: bool = True,
        torque0: str = 'loads', sensor_delay: float = 0.0,
        plant_mass_scale: float = 1.0, load_estimate: float = 0.0) -> dict:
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
    ``load_estimate`` (seconds; 0: off) estimates the loads from the transducers: over a
    stride the mean vertical ground force is the weight (the vertical momentum is periodic),
    so its ratio to the model's weight, low-passed with this time constant, scales every
    F_Lj of K_j.  Every inverse-dynamics load scales with a uniform mass error, so this
    corrects one exactly once the estimate has settled (``load_scale`` in the record).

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
    if torque0 not in ('loads', 'zero'):
        raise ValueError(f"torque0 must be 'loads' or 'zero', got {torque0!r}")
    bm = bm if bm is not None else BipedModel()
    plant = Plant(bm, rigid_parallelogram=rigid_parallelogram, mass_scale=plant_mass_scale)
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
    trans_c = TransducerCompensation(syn, bm, comp_params) \
        if compensation in ('transducer', 'auto') else None
    threshold = gyro_c.p.threshold
    weight = bm.total_mass * -float(bm.model.opt.gravity[2])
    scale = 1.0
    a_le = 1.0 - math.exp(-control_dt / load_estimate) if load_estimate > 0.0 else 0.0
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
    t_fall = math.nan
    n_done = N
    # sensor readings at every physics step of the last n_delay steps (oldest first)
    past: deque = deque(maxlen=n_delay + 1)
    if n_delay:
        past.append(_read_sensors(plant))           # the state before t = 0: the initial one
    for k in range(N):
        t = k * control_dt
        while pushes and pushes[0].t <= t + 1e-12:
            p = pushes.pop(0)
            plant.push(p.body, p.force, p.duration)
        now = _read_sensors(plant)
        if n_delay == 0:
            past.append(now)
        q, dq, forces, gyro, quat, pads, soles = past[0]    # sensor_delay old
        ref, dref = fg(t), fg(t, 1)
        anchor = fg.anchor(t)
        ka = SIDES.index(anchor)
        t_abs = t0 + t
        i = fg.sample(t)
        sole, R = soles[anchor]
        xi, _ = gyro_c.tipping(anchor, q, dq, gyro, quat)
        path = compensation
        if compensation == 'auto':
            path = 'transducer' if all_loaded(forces[3 * ka:3 * ka + 3], threshold) else 'gyro'
        if path == 'gyro':
            dM = gyro_c.moments(t_abs, anchor, q, dq, gyro, quat, fg, t)
        elif path == 'transducer':
            dM = trans_c.moments(t_abs, i, anchor, forces, pads, sole, R)
            if not np.any(dM):
                path = 'none'
        else:
            dM = np.zeros(_N8)
            path = 'none'
        if a_le:
            # the load estimate: the mean vertical ground force is the weight (the vertical
            # momentum is periodic), so its ratio to the model's weight scales every F_Lj
            scale += a_le * (float(np.sum(forces)) / weight - scale)
        K = ff.equivalent_input(t, dref, sp, scale) if feedforward else np.zeros(_N8)
        tq = np.array([servos[j].step(control_dt, ref[j] + K[j], q[j], dq[j], dM[j])
                       for j in range(_N8)])
        q, dq, forces, _, _, pads, soles = now
        sole, R = soles[anchor]
        pos, bq = plant.base_pose()
        rec['q'][k], rec['dq'][k], rec['q_ref'][k] = q, dq, ref
        rec['torques'][k], rec['dM'][k], rec['forces'][k] = tq, dM, forces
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
