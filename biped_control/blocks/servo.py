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

"""The pneumatic phi_j-servo of Fig. 18 and its "proper signal generator" (equivalent input K_j).

Servo model (one joint; every parameter may also be a numpy array for a bank of joints)
    The position command is ``u = phi_j(t) + K_j(t)`` (the function generator's programmed angle
    plus the equivalent input of the signal generator).  A proportional valve with rate
    (tachometer) feedback demands the torque

        ``tau_cmd = kp (u - phi) - kd phi' + dM``,

    where ``dM`` is the additive compensating moment of the supplementary feedback of Fig. 18
    (eq. 30; it goes through the same valve).  The chamber pressure, i.e. the joint torque
    ``tau``, follows the demand with a first-order lag of time constant ``tau_a``:

        ``tau_a tau' + tau = tau_cmd``,      ``|tau| <= tau_max``  (supply pressure),

    optionally with a slew limit ``|tau'| <= rate_max``.  :meth:`PneumaticServo.step` holds
    ``tau_cmd`` over the step (zero-order hold) and integrates the lag exactly:
    ``tau(t + dt) = tau_cmd + (tau(t) - tau_cmd) exp(-dt / tau_a)``, then applies the slew limit
    and the saturation.

Where the two loops close (the position loop over the graph, the rate loop at the drive)
    The valve law splits in two parts that see different sensors.  The position channel
    ``v = kp (u - phi) + dM`` (:func:`valve_demand`, saturated at the plant's
    ``limits.max_torque``) is what a joint_servo node computes from
    the joint angle it receives over the node graph, ``sensor_delay`` late.  The tachometer
    channel ``- kd phi'`` is summed at the valve itself, from the drive's own tachometer, so
    it acts on the rate of the instant: :meth:`PneumaticServo.drive` (``tau_cmd = v - kd
    phi'``, then the lag and the saturation) is the drive, simulated with the plant
    (:class:`biped_control.plant.simulation.Plant` with ``drives``) at every physics step.
    This is the analog servo amplifier of the 1972 machine, and the velocity loop of every
    servo drive since.  It is also what the closed loop needs: with the whole PD law on a
    delayed reading, 1 ms of delay destabilizes the light bodies under the large rate gain
    (the swing leg, the pelvis between the hips and the trunk, at 60-75 Hz); with the rate
    loop at the drive the loop linearized over a step is as stable with 5 ms of delay as
    without (python bench/bench_delay_modes.py, docs/bench/delay_modes.md).  Both parts
    together are exactly :meth:`PneumaticServo.step`, so K_j below is unchanged.

"Reasonable (not high) gain" (Fig. 18 text)
    On a joint of reflected inertia ``J`` the loop is ``J tau_a s^3 + J s^2 + kd s + kp = 0``;
    Routh's criterion gives stability iff ``kd > tau_a kp``, whatever ``J``.
    :meth:`ServoParams.from_bandwidth` places the PD poles at ``omega_n = 2 pi f_n`` with damping
    ``zeta`` (``kp = J omega_n^2``, ``kd = 2 zeta J omega_n``), so the criterion reads
    ``omega_n < 2 zeta / tau_a`` (53 rad/s, 8.5 Hz for the defaults).  The default ``f_n = 2.5 Hz``
    sits a factor 3.4 below that limit and only about 2.5 times above the stride frequency
    (~1 Hz), i.e. a deliberately modest gain: the servo alone lets the load pull it far off the
    program (a 45 N m gravity load on a 2.5 kg m^2 leg gives 0.07 rad static error), which is
    what the signal generator is for.

Equivalent input ("estimation of the nonlinear transfer function", Fig. 18 text)
    If the servo tracks the program exactly (``phi = phi_j``) and must deliver the nominal load
    ``F_L(t)`` (the drive torque computed from the kinematic-dynamic algorithm,
    :meth:`synthesis.zmp.ZmpDynamics.joint_loads`), the lag equation with ``tau = F_L`` gives
    ``tau_cmd = F_L + tau_a F_L'``; solving the valve law for ``u - phi_j`` gives exactly

        ``K = (F_L + tau_a F_L' + kd phi_j' - dM) / kp``

    (:func:`equivalent_input`).  ``K`` is the inverse of the servo's transfer function from
    command to torque along the program, which is the paper's "estimation of the nonlinear
    transfer function that gives the equivalent input signal K_j(t)"; for this linear servo
    model the inverse is exact, and it is invalid only where the demanded torque (or its rate)
    exceeds the saturation: there the servo cannot deliver ``F_L`` whatever ``u`` is.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Optional

import numpy as np
from numpy.typing import ArrayLike


@dataclass(frozen=True)
class ServoParams:
    """Parameters of one pneumatic joint servo (SI units).

    Defaults: a joint of 1 kg m^2 reflected inertia at ``f_n = 2.5 Hz``, ``zeta = 0.8``
    (``kp = 1 * (2 pi 2.5)^2 = 246.7 N m/rad``, ``kd = 2 * 0.8 * 1 * 2 pi 2.5 = 25.1 N m s/rad``);
    ``tau_a = 30 ms``, the middle of the 20-40 ms a pneumatic valve + chamber needs to build up
    pressure; ``tau_max = 150 N m``, about 2 N m/kg for a 70 kg biped, above the 1.5 N m/kg peak
    ankle and hip moments of human walking; no slew limit.  Use :meth:`from_bandwidth` for a
    particular joint (the reflected inertias are the diagonal of ``A`` of eq. 28).
    """

    kp: float = 246.74011002723396   #: N m/rad, position gain
    kd: float = 25.132741228718345   #: N m s/rad, rate (tachometer) gain
    tau_a: float = 0.03              #: s, actuator (pressure) lag time constant
    tau_max: float = 150.0           #: N m, torque saturation (symmetric)
    rate_max: Optional[float] = None  #: N m/s, torque slew limit (None: unlimited)

    def __post_init__(self) -> None:
        """Check signs and Routh's stability criterion ``kd > tau_a kp``."""
        kp, kd = np.asarray(self.kp, float), np.asarray(self.kd, float)
        ta, tm = np.asarray(self.tau_a, float), np.asarray(self.tau_max, float)
        if np.any(kp <= 0) or np.any(kd < 0):
            raise ValueError(f'need kp > 0 and kd >= 0, got kp={self.kp}, kd={self.kd}')
        if np.any(ta <= 0) or np.any(tm <= 0):
            raise ValueError(f'need tau_a > 0 and tau_max > 0, got {self.tau_a}, {self.tau_max}')
        if self.rate_max is not None and np.any(np.asarray(self.rate_max, float) <= 0):
            raise ValueError(f'rate_max must be positive or None, got {self.rate_max}')
        if np.any(kd <= ta * kp):
            raise ValueError(f'unstable servo: Routh needs kd > tau_a kp, got kd={self.kd}, '
                             f'tau_a kp={ta * kp}')

    @classmethod
    def from_bandwidth(cls, inertia: float, bandwidth_hz: float = 2.5, zeta: float = 0.8,
                       tau_a: float = 0.03, tau_max: float = 150.0,
                       rate_max: Optional[float] = None) -> 'ServoParams':
        """Return the parameters placing the PD poles at ``2 pi bandwidth_hz`` with ``zeta``.

        ``inertia`` [kg m^2] is the joint's reflected inertia (e.g. ``A[j, j]`` of eq. 28 at the
        current pose); ``kp = J w^2``, ``kd = 2 zeta J w``.  Raises ``ValueError`` when the lag
        makes that loop unstable (``w >= 2 zeta / tau_a``).
        """
        if not inertia > 0 or not bandwidth_hz > 0 or not zeta > 0:
            raise ValueError('inertia, bandwidth_hz and zeta must be positive')
        w = 2.0 * math.pi * bandwidth_hz
        return cls(kp=inertia * w * w, kd=2.0 * zeta * inertia * w, tau_a=tau_a,
                   tau_max=tau_max, rate_max=rate_max)

    def stability_ratio(self) -> float:
        """Return ``kd / (tau_a kp)`` (> 1: stable on any pure inertia; the Routh margin)."""
        return float(np.min(np.asarray(self.kd) / (np.asarray(self.tau_a) * self.kp)))


class PneumaticServo:
    """One pneumatic joint servo of Fig. 18: PD valve law, first-order pressure lag, saturation.

    The only state is the current joint torque ``torque`` [N m].  No hidden globals: two servos
    with the same parameters and the same inputs give the same outputs.
    """

    def __init__(self, params: ServoParams | None = None, torque0: ArrayLike = 0.0):
        """Create the servo with ``params`` (default :class:`ServoParams`) and initial torque."""
        self.params = params if params is not None else ServoParams()
        self._t0 = torque0
        self.reset(torque0)

    def reset(self, torque0: ArrayLike | None = None) -> None:
        """Reset the torque state to ``torque0`` (default: the constructor's value), clipped."""
        t0 = self._t0 if torque0 is None else torque0
        p = self.params
        tm = p.tau_max
        self.torque = np.clip(np.asarray(t0, dtype=float), -tm, tm)
        # one drive (a joint_servo node): the same law in plain floats, ten times cheaper
        self._scalar = self.torque.ndim == 0 and all(
            np.ndim(v) == 0 for v in (p.kp, p.kd, p.tau_a, p.tau_max)) and p.rate_max is None
        if self._scalar:
            self._kp, self._kd, self._tm = float(p.kp), float(p.kd), float(p.tau_max)
            self._ta = float(p.tau_a)
            self._dt = None

    def drive(self, dt: float, demand: ArrayLike, dphi: ArrayLike) -> float | np.ndarray:
        """Advance the drive by ``dt`` [s] on the valve ``demand`` [N m]; return the torque.

        The drive's part of the valve law: ``tau_cmd = demand - kd phi'`` with ``dphi`` the
        drive's own tachometer rate [rad/s] of the instant, then the lag, the slew limit and
        the saturation as :meth:`step` (which is ``drive(dt, kp (u - phi) + dM, dphi)``).
        ``demand`` is the position channel :func:`valve_demand` of the servo node.
        """
        if not dt > 0:
            raise ValueError(f'dt must be positive, got {dt}')
        p = self.params
        cmd = np.asarray(demand, float) - p.kd * np.asarray(dphi, float)
        decay = np.exp(-dt / np.asarray(p.tau_a, float))
        new = cmd + (self.torque - cmd) * decay
        if p.rate_max is not None:
            lim = np.asarray(p.rate_max, float) * dt
            new = self.torque + np.clip(new - self.torque, -lim, lim)
        self.torque = np.clip(new, -p.tau_max, p.tau_max)
        return float(self.torque) if self.torque.ndim == 0 else self.torque.copy()

    def step(self, dt: float, u: ArrayLike, phi: ArrayLike, dphi: ArrayLike,
             dM: ArrayLike = 0.0) -> float | np.ndarray:
        """Advance the servo by ``dt`` [s] and return the joint torque at the end of the step.

        ``u`` [rad] is the position command (``phi_j + K_j``), ``phi`` [rad] and ``dphi``
        [rad/s] the measured joint angle and rate, ``dM`` [N m] the compensating moment.  The
        demand is held over the step and the lag integrated exactly (``exp(-dt / tau_a)``), then
        the slew limit (``|change| <= rate_max dt``) and the saturation ``+-tau_max`` apply.
        """
        if not dt > 0:
            raise ValueError(f'dt must be positive, got {dt}')
        if self._scalar and type(u) is type(phi) is type(dphi) is type(dM) is float:
            if dt != self._dt:
                self._dt, self._decay = dt, math.exp(-dt / self._ta)
            cmd = self._kp * (u - phi) - self._kd * dphi + dM
            new = cmd + (float(self.torque) - cmd) * self._decay
            self.torque = min(max(new, -self._tm), self._tm)
            return self.torque
        return self.drive(dt, valve_demand(self.params.kp, u, phi, dM), dphi)


def valve_demand(kp, u, phi, dM=0.0, limit=math.inf):
    """Return the position channel of the valve law, ``kp (u - phi) + dM`` [N m], saturated.

    What a joint_servo node sends to its drive: ``u = phi_j + K_j`` [rad], ``phi`` the joint
    angle the node has received [rad], ``dM`` the compensating moment [N m]; floats or arrays.
    The amplifier saturates the demand at ``+-limit`` (the nodes and the reference loop use
    the plant's ``limits.max_torque``, config/biped.yaml).  Along the program the demand is
    ``F_L + tau_a F_L' + kd phi_j'``, so it exceeds the torque limit where the rate is large
    (1.35 kN m at the knee in the level gait); the drive adds its own rate feedback
    (:meth:`PneumaticServo.drive`) and saturates the torque.
    """
    if type(kp) is type(u) is type(phi) is type(dM) is float:
        return min(max(kp * (u - phi) + dM, -limit), limit)
    lim = np.asarray(limit, float)
    return np.clip(np.asarray(kp, float) * (np.asarray(u, float) - phi) + dM, -lim, lim)


def demand_rate(kp: float, u: float, u_next: float, dt: float, phi_rate: float) -> float:
    """Return the rate [N m/s] of the valve demand ``kp (u - phi) + dM`` over the next tick.

    ``u``, ``u_next``: the command ``phi_j + K_j`` [rad] at the tick and ``dt`` later;
    ``phi_rate`` the joint's measured rate [rad/s].  The demand of the next tick, on the
    reading extrapolated with its rate (``phi + dt phi_rate``) and the same ``dM``, less this
    tick's, over ``dt``: ``kp ((u_next - u) / dt - phi_rate)``.  A servo sends it with its
    demand (the ``velocity`` of its joint_commands) so that a plant which must step a tick
    before that tick's demand has arrived (real time) holds the demand to first order
    (:func:`held_demand`) instead of at its old value: the old value misses the program's and
    the feedforward's motion over the delay (measured in docs/bench/realtime.md).
    """
    return kp * ((u_next - u) / dt - phi_rate)


#: How far (s) a late demand is extrapolated with its rate, at most (:func:`held_demand`; the
#: plant simulator's command_hold): a few ticks at the graph's rates, not a prediction.
HOLD_HORIZON_S = 0.02
#: How a plant holds a demand that came late: with its rate (:func:`held_demand`), or as it was.
COMMAND_HOLDS = ('first_order', 'zero_order')


def held_demand(demand: float, rate: float, age: float, horizon: float = HOLD_HORIZON_S,
                limit: float = math.inf) -> float:
    """Return a demand ``age`` seconds old held to first order: ``demand + rate age``.

    The extrapolation stops at ``horizon`` seconds (beyond, the demand of ``horizon`` is
    held); the result is saturated at ``+-limit`` as :func:`valve_demand`'s.
    """
    return min(max(demand + rate * min(max(age, 0.0), horizon), -limit), limit)


def stance_command(gain: float, error, load_share) -> np.ndarray:
    """Return the command offset [rad] that raises a drive's feedback gain in stance.

    Added to ``u = phi_j + K_j``, ``(gain - 1) w (phi_j - phi)`` makes the position channel
    ``kp (phi_j - phi) (1 + (gain - 1) w) + kp K_j``: the feedback gain raised to ``gain kp``
    in proportion to ``w``, the share of the ground force the drive's foot carries (0 in
    swing, 1 in single support), the feedforward ``kp K_j`` unchanged.  Why: a stance ankle of
    gain ``kp`` holds the body, an inverted pendulum of gravity stiffness ``m g l`` about it,
    with the net stiffness ``kp - m g l`` only; with the defaults (``kp`` = 1049 N m/rad,
    ``m g l`` about 630 N m/rad on the level gait) a disturbance moment ``D`` leaves the ankle
    ``D / (kp - m g l)`` off its program and its torque ``kp / (kp - m g l)``, about 2.5, times
    ``D`` off the planned one, i.e. the centre of pressure that far from the law
    (docs/benchmarks.md, "The stance ankle's net stiffness"; the CoP's lag turned out to be
    the body's motion, not this).  An option of the reference loop (``stance_gain``), measured
    there and not a default: it lands the heel on time and carries larger pushes, but falls
    at 100 Hz control, and with 5 ms of sensor delay unless the servo takes its error at the
    reading's time (``program_at_reading``).
    ``error`` (``phi_j - phi``) and ``load_share`` are floats or arrays broadcast together.
    """
    return (float(gain) - 1.0) * np.asarray(load_share, float) * np.asarray(error, float)


def load_shares(forces: ArrayLike) -> np.ndarray:
    """Return each foot's share of the measured vertical ground force (2,): (left, right).

    ``forces`` (6,) are the pads A, B, C of the left then the right foot [N]; both shares are
    0 without ground force.
    """
    f = np.asarray(forces, float)
    fl, fr = float(np.sum(f[:3])), float(np.sum(f[3:6]))
    tot = fl + fr
    return np.array([fl / tot, fr / tot]) if tot > 0.0 else np.zeros(2)


def equivalent_input(F_L: ArrayLike, dF_L: ArrayLike, phi: ArrayLike, dphi: ArrayLike,
                     params: ServoParams | None = None, dM: ArrayLike = 0.0
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Return (K, valid): the equivalent input signal K_j(t) of Fig. 18 and its validity mask.

    Inverse of the servo model along the program: with ``phi = phi_j(t)`` tracked exactly, the
    lagged torque equals the nominal load ``F_L(t)`` iff the command is ``u = phi_j + K`` with

        ``K = (F_L + tau_a F_L' + kd phi_j' - dM) / kp``  [rad]

    (lag: ``tau_cmd = F_L + tau_a F_L'``; valve law: ``tau_cmd = kp K - kd phi_j' + dM``).
    This is the paper's "estimation of the nonlinear transfer function which gives the
    equivalent input signal K_j(t)"; here exact because the servo model is linear.  ``K`` does
    not depend on ``phi`` for this law (``phi`` is accepted for the general signature and fixes
    the broadcast shape).  Vectorized: ``F_L`` [N m], ``dF_L`` [N m/s], ``phi`` [rad],
    ``dphi`` [rad/s] broadcast together.

    ``valid`` is False where the inverse does not hold because the servo cannot deliver the
    demanded torque: ``|F_L| > tau_max`` or, with a slew limit, ``|F_L'| > rate_max``.  There the
    servo saturates and the tracking error grows whatever ``K`` is.
    """
    p = params if params is not None else ServoParams()
    F_L, dF_L = np.asarray(F_L, float), np.asarray(dF_L, float)
    phi, dphi = np.asarray(phi, float), np.asarray(dphi, float)
    K = (F_L + p.tau_a * dF_L + p.kd * dphi - dM) / p.kp + 0.0 * phi
    valid = np.abs(F_L) <= p.tau_max
    if p.rate_max is not None:
        valid = valid & (np.abs(dF_L) <= p.rate_max)
    valid = np.broadcast_to(valid, K.shape).copy()
    return K, valid
