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

"""Programs along the synergy for the blocks of Fig. 18: windows, loads, servo parameters.

* :class:`ProgramWindow` — a stretch of a program published ahead of time (positions and
  velocities at known times), evaluated by cubic Hermite interpolation: what a servo does with
  the function generator's and the load feedforward's messages.
* :class:`LoadProgram` — the nominal servo loads F_Lj(t) of the synergy (inverse dynamics
  along the program, "assuming that the system obeys the algorithm") and their rate, periodic
  in T, by trigonometric interpolation of the stored samples.
* :func:`make_servo_params` / :func:`drive_servo_params` — the servo parameters of the 8
  drives from a bandwidth and each drive's reflected inertia (the diagonal of the sensitivity
  matrix A of eq. 28, geometric mean over the period), so that the servos, the load
  feedforward and the in-process reference loop (biped_control.run.control_loop) share one model.
"""

from __future__ import annotations

from bisect import bisect_left
from typing import Sequence

import numpy as np

from ..names import COORDS
from .servo import equivalent_input, ServoParams
from ..synergy_file import Synergy

_N8 = len(COORDS)


class ProgramWindow:
    """Positions and velocities of m channels at n increasing times (absolute, s)."""

    def __init__(self, times, positions, velocities):
        """Check shapes and finiteness; raise ValueError with the reason."""
        self.t = np.asarray(times, dtype=float)
        self.q = np.asarray(positions, dtype=float).reshape(len(self.t), -1)
        self.dq = np.asarray(velocities, dtype=float).reshape(len(self.t), -1)
        if len(self.t) < 2:
            raise ValueError('a program window needs at least two points')
        if self.q.shape != self.dq.shape:
            raise ValueError('positions and velocities differ in shape')
        if not (np.all(np.isfinite(self.t)) and np.all(np.isfinite(self.q))
                and np.all(np.isfinite(self.dq))):
            raise ValueError('a program window holds NaN or inf')
        if np.any(np.diff(self.t) <= 0):
            raise ValueError('the times of a program window must increase')
        # plain floats for the per-tick scalar path (value): numpy scalar arithmetic costs
        # about ten times more than Python's at this size
        self._tl = self.t.tolist()
        self._q0 = self.q[:, 0].tolist()
        self._v0 = self.dq[:, 0].tolist()

    def covers(self, t: float) -> bool:
        """Return whether t lies within the window."""
        return self._tl[0] <= t <= self._tl[-1]

    def value(self, t: float) -> float:
        """Return the position of channel 0 at t (cubic Hermite, clamped), as a float.

        The same interpolant as :meth:`at`, in plain Python: a servo evaluates it every tick.
        """
        tl = self._tl
        t = min(max(t, tl[0]), tl[-1])
        k = min(max(bisect_left(tl, t) - 1, 0), len(tl) - 2)
        h = tl[k + 1] - tl[k]
        s = (t - tl[k]) / h
        s2 = s * s
        s3 = s2 * s
        return ((2 * s3 - 3 * s2 + 1) * self._q0[k] + (s3 - 2 * s2 + s) * h * self._v0[k]
                + (-2 * s3 + 3 * s2) * self._q0[k + 1] + (s3 - s2) * h * self._v0[k + 1])

    def at(self, t: float) -> tuple:
        """Return (positions, velocities) at t by cubic Hermite interpolation (clamped)."""
        t = min(max(t, self.t[0]), self.t[-1])
        k = int(np.clip(np.searchsorted(self.t, t) - 1, 0, len(self.t) - 2))
        h = self.t[k + 1] - self.t[k]
        s = (t - self.t[k]) / h
        h00, h10 = 2 * s ** 3 - 3 * s ** 2 + 1, s ** 3 - 2 * s ** 2 + s
        h01, h11 = -2 * s ** 3 + 3 * s ** 2, s ** 3 - s ** 2
        q0, q1, v0, v1 = self.q[k], self.q[k + 1], self.dq[k], self.dq[k + 1]
        q = h00 * q0 + h10 * h * v0 + h01 * q1 + h11 * h * v1
        d00, d10 = (6 * s ** 2 - 6 * s) / h, 3 * s ** 2 - 4 * s + 1
        d01, d11 = (-6 * s ** 2 + 6 * s) / h, 3 * s ** 2 - 2 * s
        dq = d00 * q0 + d10 * v0 + d01 * q1 + d11 * v1
        return q, dq


class LoadProgram:
    """F_Lj(t) and F_Lj'(t) of a synergy, periodic in T.

    ``syn.loads`` (n, 8) is interpolated linearly and periodically; the rate comes from
    periodic central differences of the samples (no ringing at the sharp load changes of the
    double support, where a trigonometric interpolation would overshoot).
    """

    def __init__(self, syn):
        """Precompute the periodic load rates."""
        self.T = syn.period
        self.L = np.asarray(syn.loads, dtype=float)
        h = self.T / len(self.L)
        self.dL = (np.roll(self.L, -1, axis=0) - np.roll(self.L, 1, axis=0)) / (2.0 * h)

    def at(self, t) -> tuple:
        """Return (F_L, F_L') at time(s) t: shapes (8,) or (len(t), 8)."""
        n = len(self.L)
        u = np.mod(np.asarray(t, dtype=float), self.T) / self.T * n
        i = np.floor(u).astype(int)
        w = (u - i)[..., None]
        i0, i1 = i % n, (i + 1) % n
        return ((1.0 - w) * self.L[i0] + w * self.L[i1],
                (1.0 - w) * self.dL[i0] + w * self.dL[i1])


def reflected_inertia(syn: Synergy, how: str = 'mean') -> np.ndarray:
    """Return the (8,) reflected inertias [kg m^2] of the drives: the diagonal of A (eq. 28).

    ``A[j, j](t)`` is computed with the anchor foot fixed, so a leg joint alternates between its
    stance value (the whole biped turning about it: 65 kg m^2 at the ankle) and its swing value
    (the distal segments only: 0.008 kg m^2 at the ankle).  ``how``: 'mean' over the period
    (the default), 'min' (the swing value), 'max' (the stance value) or
    'geometric' (the geometric mean).
    """
    d = np.diagonal(np.asarray(syn.A)[:, :, :_N8], axis1=1, axis2=2)
    if how == 'mean':
        return d.mean(axis=0)
    if how == 'min':
        return d.min(axis=0)
    if how == 'max':
        return d.max(axis=0)
    if how == 'geometric':
        return np.exp(np.log(d).mean(axis=0))
    raise ValueError(f"how must be 'mean', 'min', 'max' or 'geometric', got {how!r}")


def default_tau_max(syn: Synergy, factor: float = 1.25, floor: float = 150.0) -> np.ndarray:
    """Return per-drive torque limits [N m]: ``max(floor, factor * peak |F_L|)``.

    The servo module's default 150 N m is below the nominal peak hip (204 N m) and knee
    (189 N m) loads of the level gait; a servo that cannot deliver F_L makes K_j invalid.
    """
    peak = np.max(np.abs(np.asarray(syn.loads)), axis=0)
    return np.maximum(floor, factor * peak)


def make_servo_params(syn: Synergy, bandwidth_hz: float | Sequence[float] = 6.0,
                      frontal_bandwidth_hz: float | None = 1.0, zeta: float = 0.8,
                      tau_a: float = 0.03, tau_max: float | Sequence[float] | None = None,
                      inertia: str | Sequence[float] = 'geometric') -> list[ServoParams]:
    """Return one :class:`ServoParams` per drive (COORDS) from the bandwidth and inertia.

    ``kp = J w^2``, ``kd = 2 zeta J w``, ``w = 2 pi f`` (:meth:`ServoParams.from_bandwidth`)
    with ``f = bandwidth_hz`` (a scalar or 8 values), except the frontal drive theta, which gets
    ``frontal_bandwidth_hz`` unless that is None.  ``J`` is a :func:`reflected_inertia` mode or
    8 values; ``tau_max`` defaults to :func:`default_tau_max`.  Why the defaults ('geometric',
    5 Hz, frontal 1 Hz) and not the mean inertia: see the module docstring.
    """
    J = (reflected_inertia(syn, inertia) if isinstance(inertia, str)
         else np.asarray(inertia, dtype=float))
    bw = np.array(np.broadcast_to(np.asarray(bandwidth_hz, dtype=float), (_N8,)))
    if frontal_bandwidth_hz is not None:
        bw[COORDS.index('frontal')] = frontal_bandwidth_hz
    tm = np.broadcast_to(default_tau_max(syn) if tau_max is None
                         else np.asarray(tau_max, dtype=float), (_N8,))
    return [ServoParams.from_bandwidth(float(J[j]), float(bw[j]), zeta, tau_a, float(tm[j]))
            for j in range(_N8)]


def drive_servo_params(syn: Synergy, bandwidth_hz: float = 6.0,
                       frontal_bandwidth_hz: float | None = 1.0, zeta: float = 0.8,
                       tau_a: float = 0.03, tau_max=None,
                       inertia: str = 'geometric') -> ServoParams:
    """Return the 8 drives' servo parameters as one ServoParams with (8,) arrays."""
    return stack_servo_params(make_servo_params(syn, bandwidth_hz, frontal_bandwidth_hz, zeta,
                                                tau_a, tau_max, inertia))


def stack_servo_params(ps: Sequence[ServoParams]) -> ServoParams:
    """Return one ServoParams with (n,) arrays from the n drives' ``ps`` (no slew limits)."""
    return ServoParams(kp=np.array([p.kp for p in ps]), kd=np.array([p.kd for p in ps]),
                       tau_a=np.array([p.tau_a for p in ps]),
                       tau_max=np.array([p.tau_max for p in ps]))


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

    The loads and their rates come from :class:`biped_control.blocks.program.LoadProgram` (linear,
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
        key = tuple(id(p) for p in params)
        if getattr(self, '_bank_key', None) != key:     # the drives' constants, stacked once
            self._bank_key, self._bank = key, stack_servo_params(params)
        return equivalent_input(F, dF, 0.0, dphi_ref, self._bank)[0]


class KnotProgram:
    """The program and K_j as the node graph's servos play them: cubic Hermite between knots.

    The function generators publish phi_j, phi_j' and the load feedforward K_j, K_j' at knots
    every ``h_ns`` nanoseconds on a grid fixed in absolute time (nodes.programs.knots_ns); a
    servo interpolates whichever window it holds between the same two knots
    (:class:`ProgramWindow`), so the program it plays is this interpolant over the whole run.
    The values at the knots are computed exactly as the nodes compute them (the generator's
    GaitSchedule, the feedforward's LoadProgram and equivalent_input with K_j' by central
    differences over one knot), so that the reference loop can play, bit for bit, what the
    graph plays.  Only the nominal program from clock time 0 (no gait change).
    """

    def __init__(self, syn: Synergy, h_ns: int, duration: float, servo: ServoParams):
        """Tabulate the knots over [0, duration] (one more on each side for K_j')."""
        from .schedule import GaitSchedule
        h_ns = int(h_ns)
        if h_ns <= 0:
            raise ValueError(f'knot spacing must be positive, got {h_ns} ns')
        n = int(duration * 1e9 // h_ns) + 3
        ns = np.arange(-1, n + 1, dtype=np.int64) * h_ns      # knots -1 .. n
        t = ns / 1e9
        q, dq, _ = GaitSchedule(syn, 0.0).evaluate(t[1:])     # the generators: from knot 0
        loads = LoadProgram(syn)
        tau = np.maximum(t, 0.0)                                 # the schedule holds t < 0 at 0
        F, dF = loads.at(tau)
        K, _ = equivalent_input(F, dF, np.zeros_like(F), syn.evaluate(tau, 1), servo)
        K = 0.0 + 1.0 * K                                        # the feedforward's blend sum
        h = (ns[1] - ns[0]) / 1e9
        dK = (K[2:] - K[:-2]) / (2 * h)
        times = t[1:-1]
        self.phi = [ProgramWindow(times, q[:-1, j], dq[:-1, j]) for j in range(_N8)]
        self.K = [ProgramWindow(times, K[1:-1, j], dK[:, j]) for j in range(_N8)]

    def command(self, t: float, feedforward: bool = True) -> list:
        """Return the 8 position commands ``phi_j(t) (+ K_j(t))`` [rad] as floats."""
        if feedforward:
            return [p.value(t) + k.value(t) for p, k in zip(self.phi, self.K)]
        return [p.value(t) for p in self.phi]
