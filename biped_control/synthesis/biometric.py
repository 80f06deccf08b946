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

"""The kinematic algorithm from biometric data: level walking on rolling feet (Figs. 4-6, eq. 46).

Vukobratovic & Stepanenko, Mathematical Biosciences 15 (1972): "for leg movement a 'real' gait
algorithm is adopted ... synthesized from data acquired from biometrical investigations"
(Fig. 4); "the supporting foot transfers from heel to toes" (Fig. 5) with the moment point
translated by +l1 (heel contact) and -l2 (toe contact) (Fig. 6); the family of gaits is
beta_d(t) = S beta°_d(t / T) (eq. 46).  This module builds that algorithm for level walking:

1. **The base gait beta°_d** is Winter's adult (biped_control/data, Appendix A subject: stride
   0.987 s, stance 59.4 %): the thigh and shank angles to the vertical and the foot's angle to
   the ground, as smooth periodic series of ``data_harmonics`` harmonics.  The model's pelvis is
   level, so its hip angle is the thigh's angle to the vertical; Winter's hip angle is measured
   against a trunk line (hip to rib-cage markers) that swings +-10 deg with the stride (std
   5.9 deg).  A level-pelvis mechanism cannot have both; ``hip_weight`` w sets the thigh angle
   to ``thigh - w (thigh - hip_Winter)`` (0: the data's thigh, 1: the data's hip), so the hip
   and the ankle share the discrepancy (docs/gait.md).
2. **Eq. 46 literally:** every external leg angle (thigh, shank, foot) is multiplied by S and
   time runs as t / T; the knee (their difference) scales with them.
3. **The rolling foot (Figs. 5, 6):** the stance foot of the program rolls on its heel pad A from
   heel strike to foot flat (phase a), stands flat until heel off (phase b) and rolls on the line
   of its pads B-C until toe off (phase c); the pads are those of config/biped.yaml (the
   transducers of Fig. 9 sit where the foot's load passes), and each pad rolls without slipping
   as in the MuJoCo model.  The foot's pitch follows the data outside phase b and is exactly
   zero in it (C3 blends of width ``flat_blend``).
4. **Closing the double support.** Each stance leg with the data's angles, on its rolling
   foot, carries the (level) pelvis along a path of its own; in the double support the two
   legs' paths do not meet on a rigid foot with these segment lengths.  The thigh and knee get
   smooth periodic corrections (``correction_harmonics`` quintic B-splines) and the toe phase
   some extra heel rise, by least squares: the closure (``closure_weight``), the corrections,
   their accelerations (``acc_weight``), the pelvis accelerations (``pelvis_weight`` against
   ``pelvis_accel``), the joint accelerations at most ACC_BOUND times Winter's.  The step
   length is an unknown of the fit.  In the swing the foot's pitch takes the knee-thigh
   correction, so that the ankle keeps the data's angle.  The support exchange is then made
   exact by inverse kinematics (:meth:`BiometricProgram._build_joints`).  No dynamics enters:
   the upper body's compensating motion is computed afterwards from the ZMP equations
   (biped_control.synthesis.synergy).

The program (``legs_all``) is the Fourier series of the resulting joint angles over the period;
the ZMP law of the half step (:class:`RollingZmpLaw`) puts the ZMP at the support point of each
phase: from the rear foot's toe line to the front heel in double support (Fig. 2), at the heel
contact in phase a, from heel through a centre point to the toe line in phase b (switching at
t_ab and t_bc), at the toe contact in phase c.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from pathlib import Path
from typing import Mapping

import numpy as np
from scipy.optimize import least_squares

from .gait import LegProgram, leg_ik, smoothstep
from ..plant.model import BipedModel
from ..params import ConfigError, fingerprint, get

_DATA = Path(__file__).resolve().parent.parent / 'data'
WINTER_FILE = _DATA / 'winterA1_derived_sagittal_angles_2pct.csv'
#: Winter's subject (the data file's source line): stance, as a fraction of the stride.
WINTER_STANCE = 0.594
#: Cycle fractions: the swing foot takes its own pitch over SWING_IN after toe off and gives it
#: back from SWING_OUT to heel strike.
SWING_IN = 0.2
#: Cycle fraction either side of a heel strike over which the support exchange is made exact.
CLOSURE_TAPER = 0.09
#: m, the height of the swing foot's pads above the ground that the fit asks for in mid-swing
#: (a soft bound: what it reaches is ``swing_clearance``, about 1 cm).
SWING_CLEARANCE = 0.012
#: The joint accelerations of the program are kept below this multiple of Winter's peaks.
ACC_BOUND = 1.5
SWING_OUT = 0.84

#: The pelvis fits of this process (BiometricProgram._fit_pelvis), by (biped fingerprint, gait,
#: S): the fit does not depend on T, so the programs of one S at several T (the (S, T) map and
#: library, Fig. 7's case) fit once.  A few dozen entries of some 60 floats each.
_FITS: dict = {}
_FITS_MAX = 64


@dataclass(frozen=True)
class BiometricSpec:
    """Parameters of the biometric kinematic algorithm (gait.yaml: gaits.level.biometric)."""

    hip_weight: float       #: w: thigh = thigh_W - w (thigh_W - hip_W)
    foot_flat: float        #: cycle fraction: the foot becomes flat (end of phase a)
    heel_off: float         #: cycle fraction: the heel rises (start of phase c)
    flat_blend: float       #: cycle fraction: width of the blends of the foot pitch to flat
    centre_hold: float      #: share of phase b in which the ZMP rests at the centre point
    centre: float | None    #: m ahead of N of the phase-b centre point; None: chosen (docs)
    correction_harmonics: int   #: harmonics of the joint-space corrections of the closure
    closure_weight: float       #: weight (1/m) of the double-support closure in the fit
    acc_weight: float           #: weight of the corrections' accelerations (per Winter's peak)
    pelvis_accel: float         #: g, the pelvis accelerations measured against this ...
    pelvis_weight: float        #: ... with this weight
    data_harmonics: int
    heel_margin: float = 0.0    #: m inside A where phase b's path starts (after an edge step)
    toe_margin: float = 0.0     #: m inside B-C where it ends (before an edge step)
    edge_step: float = 0.0      #: cycle fraction: width of the two edge steps
    #: cycle fraction: the blend to flat before foot flat (None: flat_blend serves both)
    land_blend: float | None = None


def parse_biometric(d: Mapping, path: str) -> BiometricSpec:
    """Validate the ``biometric`` section of a gait; errors name the key."""
    c = d.get('centre', 'auto')
    spec = BiometricSpec(
        hip_weight=get(d, 'hip_weight', path, lo=0.0, hi=1.0),
        foot_flat=get(d, 'foot_flat', path, lo=0.0, lo_open=True, hi=0.5),
        heel_off=get(d, 'heel_off', path, lo=0.0, lo_open=True, hi=0.5),
        flat_blend=get(d, 'flat_blend', path, lo=0.0, lo_open=True, hi=0.1),
        centre_hold=get(d, 'centre_hold', path, lo=0.0, hi=0.9),
        centre=None if c == 'auto' else get(d, 'centre', path, lo=-0.3, hi=0.3),
        correction_harmonics=get(d, 'correction_harmonics', path, 'int', lo=1, hi=30),
        closure_weight=get(d, 'closure_weight', path, lo=1.0, hi=1e6),
        acc_weight=get(d, 'acc_weight', path, lo=0.0, hi=10.0),
        pelvis_accel=get(d, 'pelvis_accel', path, lo=0.01, lo_open=True, hi=2.0),
        pelvis_weight=get(d, 'pelvis_weight', path, lo=0.0, hi=100.0),
        data_harmonics=get(d, 'data_harmonics', path, 'int', lo=4, hi=24),
        heel_margin=get(d, 'heel_margin', path, lo=0.0, hi=0.1) if 'heel_margin' in d else 0.0,
        toe_margin=get(d, 'toe_margin', path, lo=0.0, hi=0.1) if 'toe_margin' in d else 0.0,
        edge_step=get(d, 'edge_step', path, lo=0.0, hi=0.1) if 'edge_step' in d else 0.0,
        land_blend=(get(d, 'land_blend', path, lo=0.0, lo_open=True, hi=0.1)
                    if 'land_blend' in d else None),
        )
    if not spec.foot_flat < spec.heel_off:
        raise ConfigError(f'{path}.heel_off: must be later than foot_flat ({spec.foot_flat})')
    if (spec.heel_margin > 0 or spec.toe_margin > 0) and spec.edge_step <= 0:
        raise ConfigError(f'{path}.edge_step: must be > 0 when heel_margin or toe_margin is set')
    if 2 * spec.edge_step >= spec.heel_off - spec.foot_flat:
        raise ConfigError(f'{path}.edge_step: the two edge steps must fit in the flat phase '
                          f'(heel_off - foot_flat = {spec.heel_off - spec.foot_flat:g})')
    return spec


class Periodic:
    """A real Fourier series over one period [0, 1) of the cycle fraction u."""

    def __init__(self, samples: np.ndarray, harmonics: int):
        """Fit ``harmonics`` harmonics to uniform samples over [0, 1) (exact for band-limited)."""
        x = np.asarray(samples, dtype=float)
        n = len(x)
        c = np.fft.rfft(x, axis=0) / n
        self.c = c[:harmonics + 1].copy()
        self.c[1:] *= 2.0
        self.k = 2 * np.pi * np.arange(harmonics + 1)
        self._dc = {}                   # nu -> the coefficients of the nu-th derivative

    def __call__(self, u, nu: int = 0) -> np.ndarray:
        """Return the series or its nu-th derivative (with respect to u) at u."""
        c = self._dc.get(nu)
        if c is None:
            c = self._dc[nu] = self.c * (1j * self.k) ** nu
        e = np.exp(1j * np.multiply.outer(np.asarray(u, dtype=float), self.k))
        return np.real(e @ c)


def winter_curves(harmonics: int = 12) -> dict:
    """Return Winter's level-walking curves as periodic series of the cycle fraction (radians).

    ``thigh`` and ``shank``: angles to the vertical, positive when the distal end is ahead;
    ``hip``, ``knee``: the data's joint angles; ``foot``: the angle of the ankle-to-MT5 marker
    line above the horizontal (the foot's pitch up to a constant); ``ankle``: dorsiflexion
    relative to heel strike.  The shank column of the file is positive with the knee ahead of
    the ankle (its knee = thigh + shank), hence the sign change.
    """
    arr = np.genfromtxt(WINTER_FILE, delimiter=',', skip_header=2)[:-1]   # 0..98 %: one cycle
    cols = {'hip': 1, 'knee': 2, 'ankle': 3, 'thigh': 5}
    out = {k: Periodic(np.radians(arr[:, i]), harmonics) for k, i in cols.items()}
    out['shank'] = Periodic(-np.radians(arr[:, 6]), harmonics)
    foot = np.radians(90.0 - arr[:, 6] - arr[:, 4])
    out['foot'] = Periodic(np.unwrap(foot), harmonics)
    out['u'] = arr[:, 0] / 100.0
    out['raw'] = {k: np.radians(arr[:, i]) for k, i in cols.items()}
    return out


def periodic_bspline_basis(u, count: int, degree: int = 5) -> np.ndarray:
    """Return the (n, count) design matrix of periodic B-splines on uniform knots over [0, 1)."""
    from scipy.interpolate import BSpline
    k = degree
    knots = (np.arange(count + 2 * k + 1) - k) / count
    um = np.mod(np.asarray(u, dtype=float), 1.0)
    D = BSpline.design_matrix(um, knots, k, extrapolate=False).toarray()
    out = D[:, :count].copy()
    out[:, :k] += D[:, count:count + k]
    return out


def _soft(x):
    """Return G(x) = x - int_0^x smoothstep: G(0) = 0, G' = 1 - smoothstep, G = 1/2 for x >= 1."""
    x = np.clip(x, 0.0, 1.0)
    return x - (7 * x ** 5 - 14 * x ** 6 + 10 * x ** 7 - 2.5 * x ** 8)


class RollingFoot:
    """The program's foot pitch and the rolling contact of a stance foot (leg plane x, z)."""

    def __init__(self, bm: BipedModel):
        """Take the pad geometry (ankle frame) of the foot of ``bm``."""
        fg = bm.foot
        self.r = float(bm.params.transducers.radius)
        self.heel = fg.pads[0][[0, 2]].copy()                  # pad A centre (x, z)
        self.toe = 0.5 * (fg.pads[1] + fg.pads[2])[[0, 2]]     # centre of pads B, C
        self.ankle_h = float(bm.params.ankle_height)
        self.n_ahead = float(fg.nominal[0])

    def ankle(self, rho: np.ndarray, pivot: np.ndarray) -> np.ndarray:
        """Return the ankle joint (x, z) when the foot, pitched toe down by rho, rolls on pivot.

        The pad centre lies at (pivot_x + r rho, ankle_h + pivot_z): flat-foot position plus the
        rolling displacement; the footprint's ankle joint (flat foot) is at (0, ankle_h).
        """
        c, s = np.cos(rho), np.sin(rho)
        px, pz = pivot
        cx = px + self.r * rho
        cz = self.ankle_h + pz
        return np.stack([cx - (px * c + pz * s), cz - (-px * s + pz * c)], axis=-1)


class BiometricProgram(LegProgram):
    """The prescribed leg synergy beta_d(t; S, T) of level walking from biometric data.

    Same interface as :class:`synthesis.gait.KinematicProgram`.  Time t runs from the left
    heel strike; half step k covers [k T/2, (k+1) T/2), its anchor (the front foot, which lands
    at its start) is the left foot for even k.  Positions in the leg plane are relative to the
    left footprint's ankle joint (flat foot) unless said otherwise.
    """

    def __init__(self, bm: BipedModel, spec, S: float = 1.0, T: float | None = None,
                 samples: int = 2048, harmonics: int = 100):
        """Build the program for step-length parameter ``S`` and period ``T`` (eq. 46)."""
        self._set_parameters(bm, spec, S, T)
        b = spec.biometric
        self.bio = b
        self.half = self.T / 2
        self.rise = 0.0
        p = bm.params
        self.l1, self.l2 = p.thigh.length, p.shank.length
        self.width = p.hip_width
        self.ankle_h = p.ankle_height
        self.foot = RollingFoot(bm)
        self.n_ahead = self.foot.n_ahead
        self.u_to = WINTER_STANCE
        self.u_ds = WINTER_STANCE - 0.5
        self.t_ds = self.u_ds * self.T
        self.reference = winter_curves(b.data_harmonics)
        self._cache = {}
        # eq. 46 scales the data's angles: beyond the joints' ranges no program can follow
        u = np.arange(200) / 200
        for name, key in (('knee', 'knee'), ('hip_pitch', 'thigh')):
            lo, hi = bm.params.joint_ranges[name]
            x = self.S * self.reference[key](u)
            if x.min() < lo - 0.2 or x.max() > hi:
                raise ValueError(f'at S = {self.S:g} the data\'s {key} angle reaches '
                                 f'{math.degrees(x.max()):.0f} deg, beyond the {name} range '
                                 f'[{math.degrees(lo):.0f}, {math.degrees(hi):.0f}] deg')
        n = samples + samples % 2
        self._n = n
        self.u = np.arange(n) / n
        self._fit_pelvis()
        self._build_joints()
        self._set_series(self.u * self.T, self.q_left, harmonics)
        self.refine_history = []
        self.zmp_law = RollingZmpLaw(self)

    # ------------------------------------------------------------------ construction
    def _data_at(self, u) -> tuple:
        """Return the program's data angles (thigh, shank, knee, foot pitch) at any real u.

        The foot pitch is the data's foot angle made exactly flat in phase b: from the data's
        angle the value at a softly clamped time u_c is subtracted (u_c = u inside phase b,
        saturating smoothly within ``flat_blend`` outside it), so the pitch is C3, zero on
        phase b and the data's shape in phases a and c; the two constant offsets this leaves
        in the swing are joined by a C3 step around mid-swing.
        """
        ref, b, S = self.reference, self.bio, self.S
        u = np.asarray(u, dtype=float)
        th = ref['thigh'](u)
        th = S * (th - b.hip_weight * (th - ref['hip'](u)))
        kn = S * ref['knee'](u)
        fd = ref['foot']
        d = b.flat_blend
        dl = d if b.land_blend is None else b.land_blend
        um = np.mod(u, 1.0)
        ff, ho = b.foot_flat, b.heel_off
        mid_swing = 0.5 * (ho + 1.0 + ff)              # opposite phase b, in [ho, 1 + ff)
        x = np.where(um < ff, um + 1.0, um)            # measured from phase b forward
        uc = np.clip(x, ff, ho)
        after = x > ho
        before = x > mid_swing                          # approaching the next foot flat
        xa = np.clip((x - ho) / d, 0.0, 1.0)
        xb = np.clip((ff + 1.0 - x) / dl, 0.0, 1.0)
        uc = np.where(after & ~before, ho + d * _soft(xa), uc)
        uc = np.where(before, ff + 1.0 - dl * _soft(xb), uc)
        off_a = fd(np.full(1, ho + 0.5 * d))[0]
        off_b = fd(np.full(1, ff - 0.5 * dl))[0]
        off = fd(uc)
        # the two saturated offsets are joined early in the swing (width 0.2 of the cycle)
        w = smoothstep((x - (WINTER_STANCE + 0.02)) / 0.2)
        far = (x > ho + d) & (x < ff + 1.0 - dl)
        off = np.where(far, off_a + (off_b - off_a) * w, off)
        rho = -S * (fd(u) - off)
        return th, th - kn, kn, rho

    def _fk_ankle(self, thigh, shank) -> np.ndarray:
        """Return the ankle relative to the hip for thigh/shank angles to the vertical."""
        return np.stack([self.l1 * np.sin(thigh) + self.l2 * np.sin(shank),
                         -(self.l1 * np.cos(thigh) + self.l2 * np.cos(shank))], axis=-1)

    def _stance_ankle(self, u, rho) -> np.ndarray:
        """Return the stance ankle (x, z) at u on the rolling foot (heel pivot before mid-flat)."""
        u = np.asarray(u, dtype=float)
        heel = u < 0.5 * (self.bio.foot_flat + self.bio.heel_off)
        out = np.empty(u.shape + (2,))
        out[heel] = self.foot.ankle(rho[heel], self.foot.heel)
        out[~heel] = self.foot.ankle(rho[~heel], self.foot.toe)
        return out

    def _corrections(self, params: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Return the joint-space corrections (thigh, knee, foot pitch) (n, 3) at u.

        Thigh and knee: periodic quintic B-splines (``correction_harmonics`` of them, local
        control: the closure needs corrections around the double support); foot pitch: two
        shapes of extra heel rise in the toe phase (zero with three derivatives at heel off,
        faded out in the early swing), so that phase b stays exactly flat.
        """
        K = self.bio.correction_harmonics
        u = np.asarray(u, dtype=float)
        _, Bm, bumps, w = self._grid(u)
        out = np.zeros((len(u), 3))
        out[:, 0] = Bm @ params[1:1 + K]
        out[:, 1] = Bm @ params[1 + K:1 + 2 * K]
        # in the swing the foot's pitch is free: it takes the knee-thigh correction, so that
        # the ankle keeps the data's angle there (w faded in after toe off and out before heel
        # strike, where the foot meets the ground)
        bump = bumps[:, :2] @ params[1 + 2 * K:3 + 2 * K]
        out[:, 2] = (1.0 - w) * bump + w * (out[:, 1] - out[:, 0]) \
            + bumps[:, 2:] @ params[3 + 2 * K:5 + 2 * K]
        return out

    def _grid(self, u: np.ndarray) -> tuple:
        """Return (data angles, B-spline matrix, toe-bump shapes, swing weight) at u (cached)."""
        key = u.tobytes()
        hit = self._cache.get(key)
        if hit is None:
            um = np.mod(u, 1.0)
            w = smoothstep((um - self.u_to) / SWING_IN) \
                * (1.0 - smoothstep((um - SWING_OUT) / (1.0 - SWING_OUT)))
            hit = (self._data_at(u), periodic_bspline_basis(u, self.bio.correction_harmonics),
                   self._toe_bumps(u), w)
            if len(self._cache) < 64:
                self._cache[key] = hit
        return hit

    def _toe_bumps(self, u) -> np.ndarray:
        """Return the shapes (n, 4) of the extra toe-phase heel rise and swing-foot pitch."""
        um = np.mod(np.asarray(u, dtype=float), 1.0)
        a, b = self.bio.heel_off, self.u_to
        m = 0.5 * (a + b)
        # faded out where the swing weight w is 1 (the foot pitch is the swing's there)
        w0 = self.u_to + SWING_IN
        fade = 1.0 - smoothstep((um - w0) / (SWING_OUT - w0))
        x1 = smoothstep((um - a) / (b - a))
        x2 = smoothstep((um - m) / (b - m))
        # and two shapes of swing-foot pitch (zero with 3 derivatives at toe off and heel
        # strike) with which the fit keeps the swing foot off the ground
        y = np.clip((um - b) / (1.0 - b), 0.0, 1.0)
        s1 = 256.0 * y ** 4 * (1.0 - y) ** 4
        y2 = np.clip((um - b) / (0.5 * (1.0 - b)), 0.0, 1.0)
        s2 = 256.0 * y2 ** 4 * (1.0 - y2) ** 4
        return np.stack([x1 * fade, x2 * fade, s1, s2], axis=-1)

    def _angles(self, params: np.ndarray, u: np.ndarray) -> tuple:
        """Return the program's (thigh, shank, knee, foot pitch) of the left leg at u."""
        u = np.asarray(u, dtype=float)
        th, _, kn, rho = self._grid(u)[0]
        c = self._corrections(params, u)
        th = th + c[:, 0]
        kn = kn + c[:, 1]
        return th, th - kn, kn, rho + c[:, 2]

    def _swing_clearance(self, params: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Return the height above the ground of the lowest pad of the left foot in its swing.

        At u (in the swing) the right foot stands in its footprint one step ahead of the left
        one's: the pelvis is the right stance chain's (the left's at u - 1/2, moved by L), and
        the left foot hangs from it on the left leg's angles.
        """
        th, sh, _, rho = self._angles(params, u)
        P = self._stance_pelvis(params, u - 0.5) + np.array([float(params[0]), 0.0])
        ank = P + self._fk_ankle(th, sh)
        c, s = np.cos(rho), np.sin(rho)
        low = np.full(len(u), np.inf)
        for px, pz in (self.foot.heel, self.foot.toe):
            low = np.minimum(low, ank[:, 1] + (-px * s + pz * c) - self.foot.r)
        return low

    def _exchange_weight(self, u: np.ndarray) -> np.ndarray:
        """Return sigma of the support exchange (_build_joints) at u in [0.5 - w, 0.5]."""
        w = CLOSURE_TAPER
        return smoothstep((np.asarray(u, dtype=float) - (0.5 - w)) / w)

    def _played_pelvis(self, params: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Return the pelvis the program plays at u in [0, 0.5).

        That is the left stance chain's, blended onto the landing right leg's before the
        exchange as :meth:`_build_joints` does.
        """
        u = np.asarray(u, dtype=float)
        P = self._stance_pelvis(params, u)
        win = u >= 0.5 - CLOSURE_TAPER
        if np.any(win):
            PR = self._stance_pelvis(params, u[win] - 0.5) + np.array([float(params[0]), 0.0])
            P[win] += self._exchange_weight(u[win])[:, None] * (PR - P[win])
        return P

    def _stance_pelvis(self, params: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Return the pelvis given by the left leg standing in its footprint at phase v."""
        th, sh, _, rho = self._angles(params, v)
        return self._stance_ankle(v, rho) - self._fk_ankle(th, sh)

    def _fit_pelvis(self):
        """Least-squares joint-space corrections that close the gait on rolling feet.

        The left leg stands for u in [0, u_to] and gives the pelvis there (its stance chain);
        in the double support [0, u_ds] the right leg, rolling on its toe pads half a period
        later in its footprint L behind, must give the same pelvis.  The data do not close
        exactly on a rigid foot with these segment lengths, so the thigh and knee receive
        smooth periodic corrections (and the toe phase some extra heel rise) chosen by least
        squares: the closure of the double support (weight ``closure_weight`` per metre), the
        size of the corrections, their accelerations, the knee's range.  The step length L is
        one of the unknowns.  The solution is kept for the process (:data:`_FITS`): the same
        biped, gait and S give the same corrections at any T.
        """
        b = self.bio
        K = b.correction_harmonics
        m = 600
        ds = np.linspace(0.0, self.u_ds, 60)
        uu = np.arange(m) / m
        S = self.S
        ref = self.reference
        peak = np.array([np.max(np.abs(ref[k](uu, 2))) for k in ('hip', 'knee', 'ankle')])
        d_uu = self._data_at(uu)
        kn_data = d_uu[2]
        q_data = np.stack([d_uu[0], d_uu[2], d_uu[2] - d_uu[0] - d_uu[3]], axis=1)
        acc_data = (np.roll(q_data, -1, axis=0) - 2 * q_data + np.roll(q_data, 1, axis=0)) * m * m
        nh = 270
        uh = np.arange(nh) * (0.5 / nh)                 # the half step the left chain carries
        usw = np.linspace(self.u_to + 0.08, 0.92, 200)   # the left leg's mid-swing
        duh = uh[1] - uh[0]

        def closure(params):
            L = params[0]
            PL = self._stance_pelvis(params, ds)
            PR = self._stance_pelvis(params, ds + 0.5) - np.array([L, 0.0])
            return PL - PR

        def residual(params):
            r = [b.closure_weight * closure(params).ravel()]
            c = self._corrections(params, uu)
            r.append(c[:, :2].ravel())
            r.append(c[:, 1] - c[:, 0] - c[:, 2])          # the ankle's deviation
            r.append(0.3 * params[1 + 2 * K:5 + 2 * K])
            cc = np.stack([c[:, 0], c[:, 1], c[:, 1] - c[:, 0] - c[:, 2]], axis=1)
            acc = (np.roll(cc, -1, axis=0) - 2 * cc + np.roll(cc, 1, axis=0)) * m * m
            r.append(b.acc_weight * (acc / (S * peak)).ravel())
            tot = np.abs(acc + acc_data) / (S * peak)          # the program's accelerations
            r.append(10.0 * np.maximum(0.0, tot - 0.95 * ACC_BOUND).ravel())
            r.append(1e3 * np.maximum(0.0, math.radians(0.5) - (kn_data + c[:, 1])))
            short = SWING_CLEARANCE - self._swing_clearance(params, usw)
            r.append(100.0 * np.maximum(0.0, short))
            # the pelvis as played: the left chain, blended before the exchange onto the
            # landing leg's (_build_joints), continued periodically by one step
            P = self._played_pelvis(params, uh)
            L = np.array([float(params[0]), 0.0])
            Pc = np.concatenate([P[-1:] - L, P, P[:1] + L])
            # at the base gait's period: the fit is the same for every T (eq. 46: t / T only)
            Pdd = np.diff(Pc, 2, axis=0) / (duh * self.spec.period) ** 2
            r.append(b.pelvis_weight * (Pdd / (9.81 * b.pelvis_accel)).ravel())
            return np.concatenate(r)

        key = (fingerprint(self.bm.params), self.spec, self.S)
        x = _FITS.get(key)
        if x is None:
            p0 = np.zeros(5 + 2 * K)
            P0 = self._stance_pelvis(p0, np.array([0.0, 0.5]))
            p0[0] = float(P0[1, 0] - P0[0, 0])
            x = least_squares(residual, p0, method='lm', xtol=1e-14, ftol=1e-14,
                              max_nfev=20000).x
            if len(_FITS) >= _FITS_MAX:
                _FITS.pop(next(iter(_FITS)))
            _FITS[key] = x
        self._params = x = x.copy()
        self.step = float(x[0])
        cl = closure(x)
        self.closure_error = float(np.max(np.hypot(cl[:, 0], cl[:, 1])))
        c = self._corrections(x, uu)
        self.correction_max_deg = [float(np.degrees(np.max(np.abs(c[:, k])))) for k in range(3)]

    def _build_joints(self):
        """Sample the corrected angles and make the support exchange exact.

        The fit closes the double support only to a fraction of a millimetre: far too coarse
        for accelerations, and the ZMP equations change their anchor at each heel strike, so
        there the pelvis given by the old anchor's chain and by the new one's must agree with
        their derivatives.  Around the exchange at u = 1/2 (the left leg the old anchor, the
        right one landing) the left leg is therefore put by inverse kinematics onto the pelvis
        P_L + sigma (P_R - P_L), sigma a C3 bump over ``CLOSURE_TAPER`` either side that is 1
        at the exchange: before it the left chain carries the pelvis (and the landing foot
        meets its footprint exactly), after it the rear foot's remaining gap, (1 - sigma) times
        the fit's closure error, is what the summary reports.  The right leg repeats the left
        half a period later, so the exchange at u = 0 is the same.
        """
        u = self.u
        p = self._params
        th, sh, kn, rho = self._angles(p, u)
        n = self._n
        h = n // 2
        w = CLOSURE_TAPER
        win = (u >= 0.5 - w) & (u <= 0.5 + w)
        uw = u[win]
        PL = self._stance_pelvis_from(th[win], sh[win], rho[win], uw)
        PR = self._stance_pelvis(p, uw - 0.5) + np.array([self.step, 0.0])
        x = (uw - (0.5 - w)) / w
        sig = np.where(uw < 0.5, smoothstep(x), 1.0 - smoothstep(x - 1.0))
        Pt = PL + sig[:, None] * (PR - PL)
        d = self._stance_ankle(uw, rho[win]) - Pt
        th_new, kn_new = leg_ik(d[:, 0], -d[:, 1], self.l1, self.l2)[:2]
        usw = np.linspace(self.u_to + 0.08, 0.92, 200)
        self.swing_clearance = float(np.min(self._swing_clearance(p, usw)))
        self.closure_fix_deg = float(np.degrees(max(np.max(np.abs(th_new - th[win])),
                                                    np.max(np.abs(kn_new - kn[win])))))
        th[win], kn[win] = th_new, kn_new
        P = np.empty((n, 2))
        P[:h] = self._stance_pelvis_from(th[:h], th[:h] - kn[:h], rho[:h], u[:h])
        P[h:] = P[:h] + np.array([self.step, 0.0])
        self.pelvis_path = P
        # the rear foot's gap in the double support after the exchange
        ds = (u >= 0.5) & (u <= self.u_to)
        Pf = self._stance_pelvis(p, u[ds] - 0.5) + np.array([self.step, 0.0])
        Pr = self._stance_pelvis_from(th[ds], th[ds] - kn[ds], rho[ds], u[ds])
        self.closure_error = float(np.max(np.hypot(*(Pf - Pr).T)))
        self.rho = rho
        self.q_left = np.stack([th, kn, kn - th - rho], axis=1)

    def _stance_pelvis_from(self, th, sh, rho, v) -> np.ndarray:
        """Return the pelvis of a left leg with these angles standing in its footprint at v."""
        return self._stance_ankle(v, rho) - self._fk_ankle(th, sh)

    def _pelvis_eval(self, params, u):
        """Return the pelvis (x, z) at u by periodic interpolation of the path (drift 2L)."""
        u = np.asarray(u, dtype=float)
        k = np.floor(u)
        f = u - k
        P = self.pelvis_path
        g = np.append(self.u, 1.0)
        x = np.interp(f, g, np.append(P[:, 0], P[0, 0] + 2 * self.step)) + 2 * self.step * k
        z = np.interp(f, g, np.append(P[:, 1], P[0, 1]))
        return np.stack([x, z], axis=-1)

    # ------------------------------------------------------------------ evaluation
    def foot_pitch(self, t, nu: int = 0) -> np.ndarray:
        """Return the left foot's planned pitch (toe down > 0) or its nu-th time derivative."""
        if not hasattr(self, '_rho_series'):
            self._rho_series = Periodic(self.rho, 200)
        u = np.asarray(t, dtype=float) / self.T
        return self._rho_series(u, nu) / self.T ** nu

    def phase(self, tau: float) -> str:
        """Return the anchor foot's contact phase at local time tau of a half step."""
        u = tau / self.T
        b = self.bio
        if u < b.foot_flat:
            return 'heel'
        if u <= b.heel_off:
            return 'sole'
        return 'toe'

    def other_phase(self, tau: float) -> str:
        """Return the other foot's contact phase ('toe' in double support, else 'swing')."""
        return 'toe' if tau < self.t_ds else 'swing'

    def phase_breaks(self) -> list:
        """Return the times in (0, T/2) where the contact phase or the ZMP law switches."""
        b = self.bio
        law = self.zmp_law
        pts = [self.t_ds, b.foot_flat * self.T, b.heel_off * self.T] + law.switch_edges()
        return sorted({float(x) for x in pts if 0 < x < self.half})

    def anchor_position(self, k: int) -> np.ndarray:
        """Return the world position of the footprint point N of half step k's anchor foot."""
        y = self.width / 2 if k % 2 == 0 else -self.width / 2
        return np.array([k * self.step, y, 0.0])

    def zmp(self, t) -> np.ndarray:
        """Return the prescribed ZMP in world coordinates at time(s) t (n, 3)."""
        tt = np.atleast_1d(np.asarray(t, dtype=float))
        k = np.floor(tt / self.half + 1e-12).astype(int)
        out = np.empty((len(tt), 3))
        for i, (kk, t1) in enumerate(zip(k, tt)):
            p = np.array(self.zmp_law.point(t1 - kk * self.half))
            if kk % 2:
                p[1] = -p[1]
            out[i] = self.anchor_position(int(kk)) + p
        return out

    def pelvis(self, t) -> np.ndarray:
        """Return the planned hip-centre (x, z) at times t (world x: footprint N frame)."""
        u = np.atleast_1d(np.asarray(t, dtype=float)) / self.T
        return self._pelvis_eval(None, u) - np.array([self.n_ahead, 0.0])

    @property
    def hip_height(self) -> float:
        """Mean height of the hip centre above the ground."""
        return float(np.mean(self.pelvis_path[:, 1]))

    @property
    def pelvis_bob(self) -> float:
        """Half the vertical excursion of the hip centre."""
        return 0.5 * float(np.ptp(self.pelvis_path[:, 1]))

    com_height = hip_height


class RollingZmpLaw:
    """The prescribed ZMP over one half step on rolling feet (Figs. 2, 5, 6).

    Frame: origin at the footprint point N of the anchor (front) foot, which lands at tau = 0;
    the rear foot's footprint is at (-L, -w).  With A the ground point under the heel pad,
    C the one under the toe pads (both rolling with the foot's pitch rho):

    * double support [0, t_ds]: from the rear foot's C to the front foot's A (share sigma, a C3
      step; Fig. 2, "an even more natural gait");
    * phase a [t_ds, t_ff]: at A (the heel contact, coordinate origin moved by +l1 = d1);
    * phase b [t_ff, t_ho]: from A to the centre point (switch around t_ab), resting there,
      then to C (switch around t_bc) -- the jumps of Fig. 5 made C3 steps filling phase b;
      with ``heel_margin`` and ``toe_margin`` (m) the path between the two switches runs from
      A + heel_margin to C - toe_margin, inside the triangle A, B, C where all three
      transducers of eqs. 35-39 carry load, and two C3 edge steps of width ``edge_step``
      (cycle fraction) join it to A at foot flat and to C at heel off (docs/gait.md,
      "A law inside the triangle");
    * phase c [t_ho, T/2]: at C (the toe contact, origin moved by -l2 = d2).

    Laterally the ZMP lies on the footprints' centre lines.  The centre point is chosen, when
    ``centre: auto``, so that the law's mean over the half step equals the mean of the ZMP that
    the legs' own motion gives with the upper body still (psi = theta = 0): the trunk then
    compensates only the fluctuation and leans about zero on average.
    """

    def __init__(self, prog: BiometricProgram):
        """Set up the law of ``prog``; choose the centre point when configured 'auto'."""
        self.prog = prog
        b = prog.bio
        T = prog.T
        self.half = prog.half
        self.t_ds = prog.t_ds
        self.t_ff, self.t_ho = b.foot_flat * T, b.heel_off * T
        f = prog.foot
        self.xa = f.heel[0] - f.n_ahead            # heel pad, flat, relative to N
        self.xc = f.toe[0] - f.n_ahead              # toe pads, flat, relative to N
        self.r = f.r
        e = b.edge_step * T
        self.e = e
        self.pa = self.xa + b.heel_margin           # where the path inside the triangle starts
        self.pc = self.xc - b.toe_margin            # ... and ends
        span = self.t_ho - self.t_ff - 2.0 * e
        w = 0.5 * (1.0 - b.centre_hold) * span
        self.sw1 = (self.t_ff + e, self.t_ff + e + w)
        self.sw2 = (self.t_ho - e - w, self.t_ho - e)
        self.t_ab = 0.5 * sum(self.sw1)
        self.t_bc = 0.5 * sum(self.sw2)
        self.step, self.width = prog.step, prog.width
        auto = self._choose_centre()        # also sets natural_mean
        self.centre = auto if b.centre is None else b.centre

    def switch_edges(self) -> list:
        """Return the start and end times of the phase-b switches (and of the edge steps)."""
        edges = [*self.sw1, *self.sw2]
        return edges + ([self.t_ff, self.t_ho] if self.e > 0 else [])

    @staticmethod
    def _step(tau: float, a: float, b: float) -> float:
        return float(smoothstep((tau - a) / (b - a))) if b > a else float(tau >= b)

    def _sigma(self, tau: float) -> float:
        return float(smoothstep(tau / self.t_ds)) if self.t_ds > 0 else 1.0

    def anchor_share(self, tau: float) -> float:
        """Return the share of the ground reaction on the anchor foot at local time tau."""
        return self._sigma(tau) if tau < self.t_ds else 1.0

    def _point(self, tau: float, centre: float) -> tuple:
        prog = self.prog
        if tau < self.t_ds:
            rho_f = float(prog.foot_pitch(tau))
            rho_r = float(prog.foot_pitch(tau + prog.half))
            s = self._sigma(tau)
            xf, yf = self.xa + self.r * rho_f, 0.0
            xr, yr = self.xc + self.r * rho_r - self.step, -self.width
            return (xr + s * (xf - xr), yr + s * (yf - yr), 0.0)
        if tau < self.t_ff:
            return (self.xa + self.r * float(prog.foot_pitch(tau)), 0.0, 0.0)
        if tau <= self.t_ho:
            # (without margins pa = xa and pc = xc: the edge steps move nothing)
            st, pa, pc = self._step, self.pa, self.pc
            s0 = st(tau, self.t_ff, self.t_ff + self.e)
            s1 = st(tau, *self.sw1)
            s2 = st(tau, *self.sw2)
            s3 = st(tau, self.t_ho - self.e, self.t_ho)
            return (self.xa + (pa - self.xa) * s0 + (centre - pa) * s1 + (pc - centre) * s2
                    + (self.xc - pc) * s3, 0.0, 0.0)
        return (self.xc + self.r * float(prog.foot_pitch(tau)), 0.0, 0.0)

    def point(self, tau: float) -> tuple:
        """Return the ZMP (x, y, z) at one local time tau of the half step."""
        return self._point(tau, self.centre)

    def __call__(self, tau) -> np.ndarray:
        """Return the ZMP (n, 3) at local times tau in [0, T/2]."""
        tt = np.atleast_1d(np.asarray(tau, dtype=float))
        return np.array([self.point(float(t)) for t in tt])

    def _choose_centre(self) -> float:
        """Return the centre point that makes the law's mean equal the natural ZMP's mean."""
        from .zmp import ZmpDynamics
        prog = self.prog
        zd = ZmpDynamics(prog.bm)
        n = 200
        tau = (np.arange(n) + 0.5) * self.half / n
        q, dq, ddq = prog.legs_all(tau)
        nat = np.zeros(n)
        a = prog.anchor_position(0)
        co, dco, ddco = np.zeros(8), np.zeros(8), np.zeros(8)
        for i, t in enumerate(tau):
            co[:6], dco[:6], ddco[:6] = q[i], dq[i], ddq[i]
            zd.place(co, dco, ddco, 'l', a, prog.phase(float(t)))
            nat[i] = zd.zmp_point(0.0)[0] - a[0]
        lo = np.array([self._point(float(t), 0.0)[0] for t in tau])
        hi = np.array([self._point(float(t), 1.0)[0] for t in tau])
        slope = float(np.mean(hi - lo))
        c = float(np.mean(nat - lo)) / slope if slope > 0 else 0.5 * (self.xa + self.xc)
        self.natural_mean = float(np.mean(nat))
        margin = 0.01
        return float(np.clip(c, self.xa + margin, self.xc - margin))


def compare_with_winter(prog, n: int = 1000) -> dict:
    """Compare a program's left hip, knee and ankle with Winter's adult (summary figures).

    Over one cycle (n samples of the program as played, ``legs_all``): the correlation r and
    the mean-removed RMS difference (degrees) per joint, the peak joint accelerations against
    Winter's (his curves' series at his period scaled to the program's period T:
    acceleration ~ 1 / T^2), and the mean knee flexion in mid-stance (20-40 % of the cycle).
    The ankle is compared with Winter's dorsiflexion relative to heel strike, so only its
    shape (mean removed) is meaningful.
    """
    ref = winter_curves()
    T = prog.T
    u = np.arange(n) / n
    q, _, ddq = prog.legs_all(u * T)
    ours = {'hip': q[:, 2], 'knee': q[:, 1], 'ankle': q[:, 0]}
    acc = {'hip': ddq[:, 2], 'knee': ddq[:, 1], 'ankle': ddq[:, 0]}
    out = {}
    for k in ('hip', 'knee', 'ankle'):
        a, b = ours[k], ref[k](u)
        d = (a - a.mean()) - (b - b.mean())
        peak_w = float(np.max(np.abs(ref[k](u, 2)))) / T ** 2
        out[k] = {'r': float(np.corrcoef(a, b)[0, 1]),
                  'rms_deg': float(np.degrees(np.sqrt(np.mean(d * d)))),
                  'peak_acc_rad_s2': float(np.max(np.abs(acc[k]))),
                  'winter_peak_acc_rad_s2': peak_w,
                  'peak_acc_ratio': float(np.max(np.abs(acc[k]))) / peak_w}
    mid = (u >= 0.2) & (u <= 0.4)
    out['midstance_knee_deg'] = float(np.degrees(np.mean(ours['knee'][mid])))
    out['winter_midstance_knee_deg'] = float(np.degrees(np.mean(ref['knee'](u)[mid])))
    return out
