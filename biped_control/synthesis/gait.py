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

"""The kinematic algorithm: the prescribed leg synergy and its ZMP law (Figs. 2, 4, 5, 6; eq. 46).

This module reads the gaits of config/gait.yaml (:func:`load_gait`) and builds their programs
(:func:`make_program`).  Level walking comes from biometric data (synthesis.biometric); the
footprint-path synthesis below serves the stairs, which have no measured curves, and
``level_flat``, the former level gait on flat feet that the node graph walks for now.

What the paper does, and what the footprint-path synthesis does (docs/gait.md):

* Paper: the leg angles beta_d(t) are taken from biometric data (Fig. 4) and scaled by eq. 46,
  beta_d(t) = S beta°_d(t/T); the ZMP "jumps" heel -> centre -> toes at t_ab, t_bc within the
  half period and then to the other foot (Fig. 5); the upper body (psi, theta) is computed from
  the ZMP equations.
* Read literally (the human stance squeezed into the half step, ZMP jumping between three points,
  full-size steps), no trunk motion can balance the gait (the centre of mass runs 0.3-0.45 m ahead
  of the ZMP late in the step).  We therefore keep the paper's structure -- legs prescribed,
  psi and theta computed (eqs. 1, 12-14) -- but synthesize the leg program so that it is
  dynamically compatible with its ZMP law:

  1. footprints every ``S * step_length`` (stairs: every tread, ``rise`` higher); each foot stays
     flat; its support lasts the data's stance (half period plus one double-support phase);
  2. the ZMP law over a half step: a double-support phase in which the ZMP passes from the toe
     point of the rear foot to the heel point of the front foot (Fig. 2), then heel -> centre ->
     toe on the front foot switching at t_ab, t_bc (Fig. 5) -- stepwise as printed when
     ``blend = 0``, else with smooth switches of width ``blend``;
  3. the pelvis moves forward so that a linear inverted pendulum of the body's centre-of-mass
     height would keep that ZMP (the periodic solution of x'' = w^2 (x - p), solved exactly in
     Fourier space), corrected for the offset between the pelvis and the whole-body centre of
     mass; it bobs vertically by the data's excursion (Winter, FK of the thigh and shank angles);
  4. the swing ankle moves between footprints on a C2 path with a data-derived lift; the joint
     angles follow by the leg's inverse kinematics in the leg plane.

  The residual that the inverted-pendulum plan leaves is what psi and theta compensate.

* Eq. 46 is implemented in its intent: S scales the step length (the horizontal excursions of the
  legs, to first order S beta°) and T the time (t/T).  For S = 1, T = T0 the program is the base
  gait beta°.

The program is periodic with period T for each leg; the right leg runs half a period after the
left one.  It is stored as a Fourier series of the joint angles (``harmonics`` terms; smooth,
with exact derivatives of every order; ``fit_error`` is its largest deviation from the
synthesized samples).
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from pathlib import Path
from typing import Mapping

import mujoco
import numpy as np

from ..blend import smoothstep
from ..plant.model import BipedModel, PROGRAM_JOINTS
from ..params import ConfigError, default_config_path, get, load_yaml

GAIT_KINDS = ('level', 'level_flat', 'upstairs', 'downstairs')
_DATA = Path(__file__).resolve().parent.parent / 'data'


@dataclass(frozen=True)
class ZmpLawSpec:
    """Parameters of the support-point law of Fig. 5 (times in units of T/2)."""

    t_ab: float
    t_bc: float
    blend: float
    heel: float
    centre: float
    toe: float
    lateral: float


@dataclass(frozen=True)
class GaitSpec:
    """One gait type of Fig. 4 as read from config/gait.yaml."""

    kind: str
    step_length: float
    period: float
    rise: float
    double_support: float
    pelvis_bob: float | str | None  #: m; None = from data; 'reach' = as high as the legs reach
    swing_lift: float
    toe_off: float                 #: rad, heel rise of the rear foot at toe off
    max_leg_extension: float
    swing_lead: float
    refine: int                    #: iterations of the multibody ZMP refinement of the pelvis
    max_vertical_accel: float      #: in g, bound on the pelvis's vertical acceleration
    nosing_ahead: float            #: m, stairs: the nosing in front of a footprint, ahead of N
    zmp: ZmpLawSpec
    biometric: object = None       #: BiometricSpec: the leg program from Winter's data


def _maybe_data(d: Mapping, key: str, path: str, lo: float, hi: float) -> float | str | None:
    if d.get(key) == 'from_data':
        return None
    if d.get(key) == 'reach':
        return 'reach'
    return get(d, key, path, lo=lo, hi=hi)


def parse_gait(data: Mapping, kind: str) -> GaitSpec:
    """Validate the gait ``kind`` of a parsed gait file; errors name the key."""
    gaits = get(data, 'gaits', '', 'map')
    g = get(gaits, kind, 'gaits', 'map')
    path = f'gaits.{kind}'
    if 'biometric' in g:
        return _parse_biometric_gait(g, kind, path)
    z = get(g, 'zmp', path, 'map')
    zp = f'{path}.zmp'
    ds = get(g, 'double_support', path, lo=0.0, hi=0.9)
    law = ZmpLawSpec(
        t_ab=get(z, 't_ab', zp, lo=0.0, lo_open=True, hi=1.0),
        t_bc=get(z, 't_bc', zp, lo=0.0, lo_open=True, hi=1.0),
        blend=get(z, 'blend', zp, lo=0.0, hi=0.5),
        heel=get(z, 'heel', zp, lo=-0.3, hi=0.3),
        centre=get(z, 'centre', zp, lo=-0.3, hi=0.3),
        toe=get(z, 'toe', zp, lo=-0.3, hi=0.3),
        lateral=get(z, 'lateral', zp, lo=-0.1, hi=0.1))
    if not law.t_ab < law.t_bc:
        raise ConfigError(f'{zp}.t_bc: must be greater than t_ab ({law.t_ab}), got {law.t_bc}')
    if not law.t_bc < 1.0:
        raise ConfigError(f'{zp}.t_bc: must be < 1 (t_bc < T/2), got {law.t_bc}')
    if ds > law.t_ab - law.blend / 2:
        raise ConfigError(f'{path}.double_support: the double-support phase ({ds} T/2) must end '
                          f'before the heel phase ends (t_ab - blend/2 = '
                          f'{law.t_ab - law.blend / 2:g} T/2)')
    if law.t_bc + law.blend / 2 > 1.0 or law.t_ab + law.blend / 2 > law.t_bc - law.blend / 2:
        raise ConfigError(f'{zp}.blend: the switches at t_ab and t_bc (width {law.blend}) overlap '
                          'each other or the end of the half period')
    if not law.heel < law.centre < law.toe:
        raise ConfigError(f'{zp}: heel < centre < toe must hold')
    return GaitSpec(
        kind=kind,
        step_length=get(g, 'step_length', path, lo=0.0, lo_open=True, hi=1.5),
        period=get(g, 'period', path, lo=0.2, hi=10.0),
        rise=get(g, 'rise', path, lo=-0.3, hi=0.3),
        double_support=ds,
        pelvis_bob=_maybe_data(g, 'pelvis_bob', path, 0.0, 0.1),
        swing_lift=get(g, 'swing_lift', path, lo=0.0, hi=0.3),
        toe_off=math.radians(get(g, 'toe_off_deg', path, lo=0.0, hi=60.0)),
        max_leg_extension=get(g, 'max_leg_extension', path, lo=0.5, hi=0.999),
        swing_lead=get(g, 'swing_lead', path, lo=0.0, hi=0.4),
        refine=get(g, 'refine', path, 'int', lo=0, hi=20),
        max_vertical_accel=get(g, 'max_vertical_accel', path, lo=0.0, hi=0.9),
        nosing_ahead=get(g, 'nosing_ahead', path, lo=0.0, hi=1.0),
        zmp=law)


def _parse_biometric_gait(g: Mapping, kind: str, path: str) -> GaitSpec:
    """Parse a gait whose legs come from biometric data: only ``period`` and ``biometric``."""
    from .biometric import WINTER_STANCE, parse_biometric
    unknown = sorted(set(g) - {'period', 'biometric'})
    if unknown:
        raise ConfigError(f'{path}.{unknown[0]}: not a key of a biometric gait (it has only '
                          'period and biometric)')
    bio = parse_biometric(get(g, 'biometric', path, 'map'), f'{path}.biometric')
    law = ZmpLawSpec(t_ab=bio.foot_flat * 2, t_bc=bio.heel_off * 2, blend=0.0, heel=0.0,
                     centre=0.0, toe=0.0, lateral=0.0)
    return GaitSpec(kind=kind, step_length=0.0,                 # the step follows from the data
                    period=get(g, 'period', path, lo=0.2, hi=10.0), rise=0.0,
                    double_support=2 * (WINTER_STANCE - 0.5), pelvis_bob=None, swing_lift=0.0,
                    toe_off=0.0, max_leg_extension=1.0, swing_lead=0.0, refine=0,
                    max_vertical_accel=0.0, nosing_ahead=0.0, zmp=law, biometric=bio)


def load_gait(kind: str = 'level', path: str | None = None) -> GaitSpec:
    """Load gait ``kind`` from a gait file (default config/gait.yaml)."""
    p = Path(path) if path is not None else default_config_path('gait.yaml')
    if kind not in GAIT_KINDS:
        raise ConfigError(f'unknown gait {kind!r}: choose one of {", ".join(GAIT_KINDS)}')
    try:
        return parse_gait(load_yaml(p), kind)
    except ConfigError as exc:
        raise ConfigError(f'{p}: {exc}') from None


def winter_reference(l_thigh: float, l_shank: float) -> dict:
    """Return Winter's level-walking curves and the quantities the synthesis takes from them.

    The hip height above the ankle and the ankle path relative to the hip follow from the
    thigh and shank angles to the vertical by forward kinematics with our segment lengths.
    """
    path = _DATA / 'winterA1_derived_sagittal_angles_2pct.csv'
    arr = np.genfromtxt(path, delimiter=',', skip_header=2)
    u = arr[:, 0] / 100.0
    th, sh = np.radians(arr[:, 5]), np.radians(arr[:, 6])
    z_hip = l_thigh * np.cos(th) + l_shank * np.cos(sh)
    stance = 0.594    # Winter subject, right toe off at 59.4 % (data file's source line)
    ds = stance - 0.5
    # the foot is flat from the end of the first double support to heel-off (about 40 %):
    # there the hip height above the ankle is the hip height above the ground less a constant
    flat = (u >= ds) & (u <= 0.40)
    bob = 0.5 * (z_hip[flat].max() - z_hip[flat].min())
    return {'u': u, 'hip': np.radians(arr[:, 1]), 'knee': np.radians(arr[:, 2]),
            'z_hip': z_hip, 'pelvis_bob': float(bob), 'stance': stance}


def bump(x: np.ndarray) -> np.ndarray:
    """Return 256 x^4 (1-x)^4 on [0, 1]: peak 1 at 1/2, first three derivatives 0 at the ends."""
    x = np.clip(x, 0.0, 1.0)
    return 256.0 * x ** 4 * (1.0 - x) ** 4


class ZmpLaw:
    """The prescribed ZMP over one half step, in the half-step frame (Figs. 2, 5, 6).

    The half-step frame has its origin at the nominal point N of the anchor (front) foot's sole,
    which lands at t = 0; the rear foot's N is at (-L, -w, -rise) (w = hip width) until it lifts
    off.  The paper's coordinate changes of Fig. 6 (translating x by +l1 at heel contact, -l2 at
    toe contact, by -d and y by d1 when the support passes to the other foot) are exactly the
    moves of this moment point; we keep one frame per half step and move the point instead.
    """

    def __init__(self, spec: GaitSpec, step: float, rise: float, width: float, half: float):
        """Set up the law for a step, hip width and half period (m, m, s)."""
        self.z = spec.zmp
        self.ds = spec.double_support
        self.step, self.rise, self.width, self.half = step, rise, width, half

    def _switch(self, u: np.ndarray, at: float) -> np.ndarray:
        b = self.z.blend
        if b == 0.0:
            return (u >= at).astype(float)
        return smoothstep((u - (at - b / 2)) / b)

    def _switch1(self, u: float, at: float) -> float:
        b = self.z.blend
        if b == 0.0:
            return 1.0 if u >= at else 0.0
        x = min(max((u - (at - b / 2)) / b, 0.0), 1.0)
        return x ** 4 * (35.0 - 84.0 * x + 70.0 * x * x - 20.0 * x ** 3)

    def anchor_share(self, t: float) -> float:
        """Return the share of the ground reaction on the anchor foot at time t of the half step.

        During the double support it is the fraction sigma by which the ZMP has moved from the
        rear foot to the anchor (the same law as the ZMP's transfer); 1 in single support.
        """
        u = t / self.half
        if u >= self.ds:
            return 1.0
        x = min(max(u / self.ds, 0.0), 1.0)
        return x ** 4 * (35.0 - 84.0 * x + 70.0 * x * x - 20.0 * x ** 3) if self.z.blend > 0 else x

    def point(self, t: float) -> tuple:
        """Return the ZMP (x, y, z) at one time t of the half step (fast scalar path)."""
        z = self.z
        u = t / self.half
        if u < self.ds:
            sig = self.anchor_share(t)
            return ((z.toe - self.step) + sig * (z.heel - z.toe + self.step),
                    (-self.width - z.lateral) + sig * (self.width + 2 * z.lateral),
                    -self.rise + sig * self.rise)
        x = z.heel + (z.centre - z.heel) * self._switch1(u, z.t_ab) \
            + (z.toe - z.centre) * self._switch1(u, z.t_bc)
        return (x, z.lateral, 0.0)

    def __call__(self, t: np.ndarray) -> np.ndarray:
        """Return the ZMP (n, 3) at times t in [0, T/2] of the half step."""
        u = np.atleast_1d(np.asarray(t, dtype=float)) / self.half
        z = self.z
        x_ss = z.heel + (z.centre - z.heel) * self._switch(u, z.t_ab) \
            + (z.toe - z.centre) * self._switch(u, z.t_bc)
        y_ss = np.full_like(u, z.lateral)
        one = np.ones_like(u)
        rear = np.stack([(z.toe - self.step) * one, (-self.width - z.lateral) * one,
                         -self.rise * one], axis=1)
        front = np.stack([z.heel * one, z.lateral * one, 0.0 * one], axis=1)
        if self.ds > 0:
            sig = smoothstep(u / self.ds) if z.blend > 0 else np.clip(u / self.ds, 0.0, 1.0)
        else:
            sig = np.ones_like(u)
        p_ds = rear + sig[:, None] * (front - rear)
        p_ss = np.stack([x_ss, y_ss, np.zeros_like(u)], axis=1)
        return np.where((u < self.ds)[:, None], p_ds, p_ss)


def lipm_periodic(p: np.ndarray, half: float, step: float, omega: float) -> tuple:
    """Return x, x', x'' solving x'' = w^2 (x - p) with x(t + T/2) = x(t) + step.

    ``p`` samples the ZMP on a uniform grid of [0, T/2) (n points).  Writing x = v t + xs and
    p = v t + ps with v = step / (T/2), xs is the periodic solution of xs'' - w^2 xs = -w^2 ps,
    exact in Fourier space: xs_k = w^2 ps_k / (w^2 + nu_k^2).
    """
    n = len(p)
    t = np.arange(n) * half / n
    v = step / half
    ps = p - v * t
    nu = 2 * np.pi * np.fft.rfftfreq(n, d=half / n)
    ck = np.fft.rfft(ps) * omega ** 2 / (omega ** 2 + nu ** 2)
    xs = np.fft.irfft(ck, n)
    dxs = np.fft.irfft(1j * nu * ck, n)
    ddxs = np.fft.irfft(-nu ** 2 * ck, n)
    return xs + v * t, dxs + v, ddxs


def leg_ik(dx: np.ndarray, dz: np.ndarray, l1: float, l2: float) -> tuple:
    """Return (hip, knee, ankle) pitch for the ankle at dx ahead of and dz below the hip.

    The foot is kept flat and the pelvis level: ankle = knee - hip (model.py conventions:
    hip flexion, knee flexion and ankle dorsiflexion positive).
    """
    d2 = dx * dx + dz * dz
    d = np.sqrt(d2)
    c_knee = np.clip((l1 * l1 + l2 * l2 - d2) / (2 * l1 * l2), -1.0, 1.0)
    knee = np.pi - np.arccos(c_knee)
    gamma = np.arctan2(dx, dz)
    delta = np.arccos(np.clip((l1 * l1 + d2 - l2 * l2) / (2 * l1 * d), -1.0, 1.0))
    hip = gamma + delta
    return hip, knee, knee - hip


# _series' 9 columns (q, q', q'' of hip, knee, ankle) for the left then the right leg, taken
# to legs_all's (derivative, PROGRAM_JOINTS) order: (ankle, knee, hip) of each leg
_LEGS_ORDER = np.array([[leg * 9 + nu * 3 + j for leg in (0, 1) for j in (2, 1, 0)]
                        for nu in range(3)])


@dataclass
class _Plan:
    t: np.ndarray          # grid over one full period [0, T)
    pelvis: np.ndarray     # (n, 2) hip-centre x, z (leg plane)
    ankle_l: np.ndarray    # (n, 2) left ankle joint x, z
    q_left: np.ndarray     # (n, 3) left hip, knee, ankle pitch


class LegProgram:
    """What every kinematic program shares: its Fourier series, the legs, the anchor.

    A subclass sets ``T``, ``half``, ``step`` and ``anchor_position`` and calls
    :meth:`_set_series` with the left leg's samples over one period.
    """

    def _set_parameters(self, bm: BipedModel, spec: GaitSpec, S: float, T) -> None:
        """Set the model, the gait and eq. 46's parameters S and T (default: the gait's T0)."""
        if not (math.isfinite(S) and S > 0):
            raise ValueError(f'S must be a positive number, got {S}')
        self.bm, self.spec, self.S = bm, spec, float(S)
        self.T = float(spec.period if T is None else T)
        if not (math.isfinite(self.T) and self.T > 0):
            raise ValueError(f'T must be a positive number, got {T}')
        self.half = self.T / 2

    def _set_series(self, t: np.ndarray, q_left: np.ndarray, harmonics: int) -> None:
        """Fit the program: ``harmonics`` harmonics of the left leg's uniform samples."""
        n = len(t)
        c = np.fft.rfft(q_left, axis=0)[:harmonics + 1] / n
        self._a0 = c[0].real
        self._ab = np.concatenate([2 * c[1:].real, -2 * c[1:].imag], axis=0)   # (2K, 3)
        self._k = np.arange(1, harmonics + 1) * (2 * np.pi / self.T)
        # [cos | sin] @ W gives (q, q', q'') side by side: one product per evaluation
        K, k = harmonics, self._k[:, None]
        a, b = self._ab[:K], self._ab[K:]
        self._W = np.block([[a, k * b, -k ** 2 * a], [b, -k * a, -k ** 2 * b]])   # (2K, 9)
        self._w0 = np.concatenate([self._a0, np.zeros(6)])
        self.harmonics = harmonics
        self.fit_error = float(np.max(np.abs(self._series(t)[0] - q_left)))

    def _series(self, t) -> tuple:
        """Return the left leg's (hip, knee, ankle) and two derivatives at times t."""
        ph = np.multiply.outer(np.asarray(t, dtype=float), self._k)     # (..., K)
        x = np.concatenate([np.cos(ph), np.sin(ph)], axis=-1) @ self._W + self._w0
        return x[..., 0:3], x[..., 3:6], x[..., 6:9]

    def legs_all(self, t) -> tuple:
        """Return the six program joints (PROGRAM_JOINTS order) and their two derivatives at t.

        ``t`` may be a scalar (each of shape (6,)) or an array (each of shape (n, 6)).
        """
        tt = np.asarray(t, dtype=float)
        if tt.ndim == 0:            # the integrator's case: the same arithmetic, less overhead
            ph = np.array((tt, tt + self.half))[:, None] * self._k                  # (2, K)
            x = np.concatenate([np.cos(ph), np.sin(ph)], axis=-1) @ self._W + self._w0
            x = x.reshape(18)[_LEGS_ORDER]
            return x[0], x[1], x[2]
        # left, right (half a period later); each leg's (hip, knee, ankle) with two derivatives
        ph = np.multiply.outer(np.stack([tt, tt + self.half], axis=-1), self._k)   # (..., 2, K)
        x = np.concatenate([np.cos(ph), np.sin(ph)], axis=-1) @ self._W + self._w0
        x = x.reshape(*x.shape[:-2], 18)[..., _LEGS_ORDER]  # (..., 3, 6): (ankle, knee, hip) x 2
        return x[..., 0, :], x[..., 1, :], x[..., 2, :]

    def legs(self, t, nu: int = 0) -> np.ndarray:
        """Return the six program joints (PROGRAM_JOINTS order) or their nu-th derivative at t."""
        return self.legs_all(t)[nu]

    def anchor(self, t: float) -> tuple:
        """Return (half-step index k, anchor side, anchor sole position, local time) at t."""
        k = int(math.floor(t / self.half + 1e-12))
        return k, ('l' if k % 2 == 0 else 'r'), self.anchor_position(k), t - k * self.half

    def zmp_half(self, tau, side: str = 'l') -> np.ndarray:
        """Return the ZMP relative to the anchor's sole point at local time tau of a half step."""
        p = self.zmp_law(tau)
        if side == 'r':
            p = p * np.array([1.0, -1.0, 1.0])
        return p

    @property
    def speed(self) -> float:
        """Mean walking speed, m/s."""
        return self.step / self.half


class KinematicProgram(LegProgram):
    """The prescribed leg synergy beta_d(t; S, T) of one gait type, with its ZMP law.

    Time t runs from the left heel strike.  The half step k covers [k T/2, (k+1) T/2); its anchor
    (the foot that stays on the ground the whole half step) is the left foot for even k and the
    right foot for odd k, at ``anchor_position(k)``.
    """

    def __init__(self, bm: BipedModel, spec: GaitSpec, S: float = 1.0, T: float | None = None,
                 samples: int = 2048, harmonics: int = 100):
        """Synthesize the program for step-length parameter ``S`` and period ``T`` (eq. 46)."""
        self._set_parameters(bm, spec, S, T)
        self.half = self.T / 2
        self.step = self.S * spec.step_length
        self.rise = spec.rise
        p = bm.params
        self.l1, self.l2 = p.thigh.length, p.shank.length
        self.width = p.hip_width
        self.ankle_h = p.ankle_height
        ref = winter_reference(self.l1, self.l2)
        self.reference = ref
        self.pelvis_bob = ref['pelvis_bob'] if spec.pelvis_bob is None else spec.pelvis_bob
        if self.pelvis_bob == 'reach':
            self.pelvis_bob = float('nan')   # set by the synthesis
        self.swing_lift = spec.swing_lift
        fg = bm.foot
        # the rear foot rolls on the pads B and C: pivot at their centres (ankle frame)
        self.toe_pivot = np.array([fg.nominal[0] + p.transducers.d2,
                                   fg.sole_z + p.transducers.radius])
        self.n_ahead = float(fg.nominal[0])   # the sole point N lies this far ahead of the ankle
        self.t_ds = spec.double_support * self.half
        reach = spec.max_leg_extension * self.leg_reach()
        if self.step > 1.4 * reach:
            raise ValueError(f'a step of {self.step:.2f} m (S = {S:g}) is beyond what the legs '
                             f'reach ({reach:.2f} m each at {spec.max_leg_extension:.3f} '
                             f'extension)')
        self.zmp_law = ZmpLaw(spec, self.step, self.rise, self.width, self.half)
        self._n = samples
        self._harmonics = harmonics
        self._plan = self._synthesize()
        # the program: a Fourier series of the left leg's joints (C-infinity, periodic in T)
        self._set_series(self._plan.t, self._plan.q_left, harmonics)

    def leg_reach(self) -> float:
        """Return thigh + shank length (hip to ankle, fully extended)."""
        return self.l1 + self.l2

    # --- the synthesis -------------------------------------------------------------------
    def _heel_rise(self, rho: np.ndarray, pivot_x: float, pivot_z: float) -> np.ndarray:
        """Return the ankle (x, z) when the foot pitches toe-down by rho about its toe pivot."""
        px, pz = self.toe_pivot
        c, s = np.cos(rho), np.sin(rho)
        return np.stack([pivot_x - (px * c + pz * s), pivot_z - (-px * s + pz * c)], axis=1)

    def _ankle_left(self, t: np.ndarray) -> tuple:
        """Return the left ankle joint (x, z) and foot pitch over one period.

        Stance: flat at the origin; in the double support that ends it (the foot is then the
        rear one) the heel rises about the toe line B-C to ``toe_off``; swing: a C2 path to the
        next footprint with the foot returning to flat by mid-swing.
        """
        n = len(t)
        out = np.zeros((n, 2))
        rho = np.zeros(n)
        out[:, 1] = self.ankle_h
        px, pz = self.toe_pivot
        t_rise, lift = self.half, self.half + self.t_ds
        dsr = (t >= t_rise) & (t < lift)
        if self.t_ds > 0:
            rho[dsr] = self.spec.toe_off * smoothstep((t[dsr] - t_rise) / self.t_ds)
            out[dsr] = self._heel_rise(rho[dsr], px, pz + self.ankle_h)
        a0 = self._heel_rise(np.array([self.spec.toe_off if self.t_ds > 0 else 0.0]), px,
                             pz + self.ankle_h)[0]
        sw = t >= lift
        tau = (t[sw] - lift) / (self.T - lift)
        lead = self.spec.swing_lead
        early, late = smoothstep(tau / (1 - lead)), smoothstep((tau - lead) / (1 - lead))
        z0, z1 = a0[1], self.ankle_h + 2 * self.rise
        x0, x1 = a0[0], 2 * self.step
        # climbing: lift before moving forward; descending: move forward before dropping
        sx, sz = (late, early) if z1 >= z0 else (early, late)
        out[sw, 0] = x0 + (x1 - x0) * sx
        out[sw, 1] = z0 + (z1 - z0) * sz + self.swing_lift * bump(tau)
        rho_end = self.spec.toe_off if self.t_ds > 0 else 0.0
        rho[sw] = rho_end * (1.0 - smoothstep(tau / 0.6))
        return out, rho

    def _pelvis_x_half(self, offset: np.ndarray, omega: float) -> tuple:
        n = len(offset)
        t = np.arange(n) * self.half / n
        pz = self.zmp_law(t)[:, 0] + self.n_ahead     # the law is about N; the plan's x about
        xc, _, _ = lipm_periodic(pz, self.half, self.step, omega)    # the anchor's ankle joint
        return xc - offset

    def _com_offset(self, plan_t, pelvis, q_left, q_right) -> tuple:
        """Return the CoM x and z relative to the hip centre along the plan (psi = theta = 0)."""
        bm = self.bm
        m, d = bm.analysis, mujoco.MjData(bm.analysis)
        off = np.zeros((len(plan_t), 2))
        coords = np.zeros(8)
        for i in range(len(plan_t)):
            coords[0], coords[1], coords[2] = q_left[i, 2], q_left[i, 1], q_left[i, 0]
            coords[3], coords[4], coords[5] = q_right[i, 2], q_right[i, 1], q_right[i, 0]
            d.qpos[:] = 0
            d.qpos[3] = 1.0
            bm.set_coords(d.qpos, coords)
            mujoco.mj_kinematics(m, d)
            mujoco.mj_comPos(m, d)
            c = d.subtree_com[bm.body['pelvis']]
            off[i] = c[0] - d.xpos[bm.body['pelvis']][0], c[2] - d.xpos[bm.body['pelvis']][2]
        return off[:, 0], off[:, 1]

    def _synthesize(self) -> _Plan:
        n = self._n + self._n % 2
        half_n = n // 2
        t = np.arange(n) * self.T / n
        th = t[:half_n]
        t_mid = 0.5 * (self.t_ds + self.half)
        ankle_l, rho_l = self._ankle_left(t)
        g = self.bm.params.gravity
        z_com = self.bm.params.leg_length + self.ankle_h + 0.08
        h_max = self.spec.max_leg_extension * (self.l1 + self.l2)
        ankle_r = np.empty_like(ankle_l)      # the right ankle in the same (left-stance) frame
        ankle_r[:half_n] = ankle_l[half_n:] - np.array([self.step, self.rise])
        ankle_r[half_n:] = ankle_l[:half_n] + np.array([self.step, self.rise])
        rise_t = self.rise * t / self.half

        def build(xp_half):
            xp = np.concatenate([xp_half, xp_half + self.step])
            if self.spec.pelvis_bob == 'reach':
                zp = self._reach_height(xp, ankle_l, ankle_r, h_max, rise_t, half_n)
            else:
                bob = self.pelvis_bob * np.cos(2 * np.pi * (th - t_mid) / self.half)
                zp0 = np.concatenate([bob, bob]) + rise_t + self.ankle_h
                zp = zp0 + self._fit_height(xp, zp0, (ankle_l, ankle_r), h_max)
            pelvis = np.stack([xp, zp], axis=1)
            return pelvis, self._ik(pelvis, ankle_l, rho_l)

        # 1. inverse-pendulum plan, corrected for the pelvis-to-CoM offset
        offset = np.zeros(half_n)
        for _ in range(4):
            omega = math.sqrt(g / z_com)
            xp_half = self._pelvis_x_half(offset, omega)
            pelvis, q_left = build(xp_half)
            q_right = np.roll(q_left, -half_n, axis=0)  # right leg = left half a period later
            ox, oz = self._com_offset(th, pelvis[:half_n], q_left[:half_n], q_right[:half_n])
            offset = ox
            z_com = float(np.mean(pelvis[:half_n, 1] - self.rise * th / self.half + oz))
        omega = math.sqrt(g / z_com)
        # 2. refinement with the exact multibody ZMP (psi = theta = 0): the sagittal ZMP error
        #    e moves the pelvis by the periodic solution of dx'' - w^2 dx = w^2 e
        #    (a fixed-point iteration: it stops, keeping the best plan, if the error grows)
        self.refine_history = []
        if self.spec.refine:
            e = self._zmp_error(t, q_left, half_n)
            self.refine_history.append(float(np.sqrt(np.mean(e * e))))
        for _ in range(self.spec.refine):
            dx, _, _ = lipm_periodic(-e, self.half, 0.0, omega)
            cand_x = xp_half + dx
            cand_pelvis, cand_q = build(cand_x)
            try:
                cand_e = self._zmp_error(t, cand_q, half_n)
            except ValueError:
                break
            rms = float(np.sqrt(np.mean(cand_e * cand_e)))
            if rms >= self.refine_history[-1]:
                break
            xp_half, pelvis, q_left, e = cand_x, cand_pelvis, cand_q, cand_e
            self.refine_history.append(rms)
        hip_h = float(np.mean(pelvis[:, 1] - rise_t) - self.ankle_h)
        self.hip_height = hip_h
        if self.spec.pelvis_bob == 'reach':
            zr = pelvis[:half_n, 1] - rise_t[:half_n]
            self.pelvis_bob = 0.5 * float(zr.max() - zr.min())
        self.com_height = z_com
        self.omega = omega
        self._rho = rho_l
        return _Plan(t, pelvis, ankle_l, q_left)

    def _zmp_error(self, t: np.ndarray, q_left: np.ndarray, half_n: int) -> np.ndarray:
        """Return x_ZMP(actual) - x_ZMP(law) over the half step for psi = theta = 0."""
        from .zmp import ZmpDynamics       # local import: zmp does not depend on gait
        n = len(t)
        c = np.fft.rfft(q_left, axis=0)
        c[self._harmonics + 1:] = 0.0         # the derivatives of the program as it is stored
        w = 2 * np.pi * np.fft.rfftfreq(n, d=self.T / n)
        q = [np.fft.irfft(c * (1j * w[:, None]) ** k, n, axis=0) for k in range(3)]
        zd = ZmpDynamics(self.bm)
        law = self.zmp_law(t[:half_n])
        a = self.anchor_position(0)
        e = np.zeros(half_n)
        co, dco, ddco = np.zeros(8), np.zeros(8), np.zeros(8)
        for i in range(half_n):
            j = (i + half_n) % n
            for dst, src in ((co, q[0]), (dco, q[1]), (ddco, q[2])):
                dst[0:3] = src[i, ::-1]
                dst[3:6] = src[j, ::-1]
            zd.place(co, dco, ddco, 'l', a)
            try:
                e[i] = zd.zmp_point(a[2] + law[i, 2])[0] - (a[0] + law[i, 0])
            except ValueError as exc:      # no ZMP: the feet would have to pull on the ground
                raise ValueError(f'the leg program is dynamically impossible at t = '
                                 f'{t[i]:.3f} s ({exc})') from None
        return e

    def _ik(self, pelvis: np.ndarray, ankle: np.ndarray, rho: np.ndarray) -> np.ndarray:
        dx = ankle[:, 0] - pelvis[:, 0]
        dz = pelvis[:, 1] - ankle[:, 1]
        hip, knee, ankle_q = leg_ik(dx, dz, self.l1, self.l2)
        return np.stack([hip, knee, ankle_q - rho], axis=1)

    def _fit_height(self, xp, zp, ankles, h_max) -> float:
        """Return the largest constant added height for which no leg exceeds its extension."""
        lo, hi = 0.0, h_max
        for _ in range(50):
            h = 0.5 * (lo + hi)
            ext = max(float(np.max(np.hypot(a[:, 0] - xp, zp + h - a[:, 1]))) for a in ankles)
            if ext > h_max:
                hi = h
            else:
                lo = h
        return lo

    def _reach_height(self, xp, ankle_l, ankle_r, h_max, rise_t, half_n, harmonics=1):
        """Return the hip height: as high as both legs' reach allows, smooth (C2) and periodic.

        The raw limit min over the legs of z_ankle + sqrt(h_max^2 - dx^2) is low-passed to its
        first ``harmonics`` harmonics of the half period and lowered until it lies under the
        limit everywhere.
        """
        lim = np.full(len(xp), np.inf)
        for a in (ankle_l, ankle_r):
            dx = np.minimum(np.abs(a[:, 0] - xp), h_max)
            lim = np.minimum(lim, a[:, 1] + np.sqrt(h_max ** 2 - dx ** 2))
        raw = lim[:half_n] - rise_t[:half_n]
        ck = np.fft.rfft(raw)
        ck[harmonics + 1:] = 0.0
        # cap the vertical acceleration of the pelvis: |z''| <= a_max for each harmonic sum
        w = 2 * np.pi * np.arange(len(ck)) / self.half
        a_max = self.spec.max_vertical_accel * self.bm.params.gravity
        peak = float(np.sum(2 * np.abs(ck[1:]) / half_n * w[1:] ** 2))
        if peak > a_max:
            ck[1:] *= a_max / peak
        low = np.fft.irfft(ck, half_n)
        low -= np.max(low - raw)
        return np.concatenate([low, low]) + rise_t

    # --- evaluation ----------------------------------------------------------------------
    def anchor_position(self, k: int) -> np.ndarray:
        """Return the world position of the nominal sole point N of half step k's anchor foot."""
        y = self.width / 2 if k % 2 == 0 else -self.width / 2
        return np.array([k * self.step, y, k * self.rise])

    def zmp(self, t) -> np.ndarray:
        """Return the prescribed ZMP in world coordinates at time(s) t (n, 3)."""
        tt = np.atleast_1d(np.asarray(t, dtype=float))
        k = np.floor(tt / self.half + 1e-12).astype(int)
        local = tt - k * self.half
        out = np.empty((len(tt), 3))
        for kk in np.unique(k):
            sel = k == kk
            p = self.zmp_law(local[sel])
            sgn = 1.0 if kk % 2 == 0 else -1.0    # mirror y for a right anchor
            out[sel] = self.anchor_position(int(kk)) + p * np.array([1.0, sgn, 1.0])
        return out

    def left_foot(self, t) -> tuple:
        """Return the left ankle joint (x, z) in the leg plane and the foot's toe-down pitch."""
        return self._ankle_left(np.mod(np.atleast_1d(np.asarray(t, dtype=float)), self.T))

    def pelvis(self, t) -> np.ndarray:
        """Return the planned hip-centre (x, z) at times t (world x; psi = theta = 0)."""
        tt = np.atleast_1d(np.asarray(t, dtype=float))
        k = np.floor(tt / self.T).astype(int)
        tl = tt - k * self.T
        shift = (2 * self.step, 2 * self.rise)
        tg = np.append(self._plan.t, self.T)
        pv = self._plan.pelvis
        base = np.stack([np.interp(tl, tg, np.append(pv[:, i], pv[0, i] + shift[i]))
                         for i in range(2)], axis=1)
        world = np.array([-self.n_ahead, 0.0])    # the plan's x is about the left ankle at t = 0
        return base + np.stack([2 * self.step * k, 2 * self.rise * k], axis=1) + world

    def phase(self, tau: float) -> str:
        """Return the anchor foot's contact phase at local time tau: always flat here."""
        return 'flat'

    def other_phase(self, tau: float) -> str:
        """Return the rear foot's phase: rolling on its toe pads in double support."""
        return 'toe' if tau < self.t_ds else 'swing'

    def phase_breaks(self) -> list:
        """Return the times in (0, T/2) where the ZMP law switches (stepwise law only)."""
        law = self.spec.zmp
        brk = [self.t_ds] if self.t_ds > 0 else []
        if law.blend == 0.0:
            brk += [law.t_ab * self.half, law.t_bc * self.half]
        return sorted({b for b in brk if 0 < b < self.half})


def make_program(bm: BipedModel, spec: GaitSpec, S: float = 1.0, T: float | None = None):
    """Return the kinematic program of a gait (BiometricProgram or KinematicProgram).

    From biometric data when the gait has a ``biometric`` section (level walking), else the
    footprint-path synthesis (level_flat and the stairs).
    """
    if spec.biometric is not None:
        from .biometric import BiometricProgram
        return BiometricProgram(bm, spec, S=S, T=T)
    return KinematicProgram(bm, spec, S=S, T=T)


def program_joint_names() -> tuple:
    """Return the joint names in the order of :meth:`KinematicProgram.legs`."""
    return PROGRAM_JOINTS
