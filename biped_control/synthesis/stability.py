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

"""The stability margin of the anthropomorphic system (eqs. 68-84, Figs. 12-17).

M. Vukobratovic and J. Stepanenko, "On the Stability of Anthropomorphic Systems", Mathematical
Biosciences 15 (1972), section "Stability margin of anthropomorphic system".  The core is pure
numpy/scipy; only the functions that read a synergy or a pose (``*_kinematics``,
:func:`pose_model`, :func:`margin_along_synergy`, :func:`tipping_program`) use the MuJoCo model.

The plane of the tipping (Figs. 12 and 15)
    The biped "balances" on its supporting foot, which turns about one of its edges by xi.
    Each plane has a horizontal axis u, the vertical h (world z), and the normal n = u x z about
    which positive xi turns, counterclockwise in the (u, h) plane, so that xi > 0 lifts the +u
    edge and the foot pivots on its -u edge (eqs. 69, 78: q = sign xi; the paper's y' is u).

    * ``'frontal'`` (the paper's "most dangerous" plane): u points from the supporting foot
      towards the other one, -y for a left anchor and +y for a right one.  xi > 0 tips the biped
      outwards, where no foot can catch it (eq. 83); xi < 0 tips it towards the other leg, whose
      contact ends the analysis (eq. 84).  In the package's coordinates (zmp.STAR_COORDS)
      xi = -xi_f for a left anchor and +xi_f for a right one.
    * ``'sagittal'``: u = +x (forward), xi = -xi_s: xi > 0 rolls the foot back onto its heel,
      xi < 0 forward onto its toes, towards the swing foot for most of the single support.

    The base point of the stick (Fig. 15) is the footprint N of the supporting foot (its sole
    site, at the height of the ground); the CoM is at (u_c, h_c) = l_2 (cos alpha, sin alpha)
    from N (eqs. 75-76).

The foot edges (:func:`foot_edges`)
    ``l1 = (l1_pos, l1_neg)``: for xi > 0 the foot pivots on the edge l1_pos behind N (u =
    -l1_pos), for xi < 0 on the edge l1_neg ahead (u = +l1_neg).  The paper's foot is symmetric
    (one l_1); the biped's is not in the sagittal plane.  Default ``source='pads'``: the foot of
    the MuJoCo model touches the ground only at the transducer pads of Fig. 9 (A at (-d1, 0), B
    and C at (d2, +-s) from N), so the edges are the pads: +-s in the frontal plane and (d1, d2)
    in the sagittal one.  The foot outline (+-foot_width/2, heel and toe) carries no contact and
    would overstate the margin by about 20 % (frontal).  The pads are taken as points: the 8 mm
    spheres roll a little as the foot tips, which the rigid edge of Fig. 12 does not.  In the
    frontal plane the support is really the triangle A-B-C, whose lateral edge is +-s only over
    the metatarsal line B-C and narrows towards A; the planar model ignores that.

Fig. 12, eqs. 68-74: the energy margin of a very slow gait (:class:`EquivalentModel`)
    A rigid body (mass m, inertia J about its CoM) on a massless foot, frozen at one instant of
    the synergy (the paper's footnote: "frozen" coefficients).  E_p(xi) = m g z_m(xi) (eqs.
    68-69) has a corner minimum at xi = 0 and a maximum E_p* at the critical angle xi*, where
    the CoM is right above the pivot (dE_p/dxi = m g y_m = 0); xi* and E_p* differ for the two
    sides.  E_k = J_0 xi'^2 / 2 with J_0 the inertia about the pivot (eqs. 70-71).  The
    stability condition is E_k + E_p <= E_p* (eqs. 72-73), i.e. xi'^2 <= 2 (E_p* - E_p)/J_0
    (eq. 74): the closed region of the (xi, xi') plane of Figs. 13-14.

    *The margin* (:meth:`EquivalentModel.margin`): with B_s = E_p*(s) - E_p(0) the energy
    barrier of side s and K = E_k + E_p - E_p(0),

        mu = 1 - K / B_s,                           s = sign xi (at xi = 0: sign xi'),

    1 at rest upright, 0 on the boundary of eq. 72, negative outside.  Beyond the critical angle
    (|xi| > |xi*|, outside the closed region whatever the rate) the potential energy is
    reflected about the hump, mu = 1 - (2 B_s - (E_p - E_p(0)) + E_k) / B_s, so that mu is
    continuous and keeps falling outwards.  ``rule='paper'`` is this, eqs. 72-74 as printed.  It
    decides the current excursion exactly: moving outwards (or at rest beyond the critical
    angle), a state outside overturns on its edge, a state inside comes back to xi = 0.  There
    the foot lands on its other edge, which the paper does not treat, and the other side's
    barrier decides: if it is the smaller one, a state inside the paper's region can still
    overturn over there.  ``rule='impacts'`` follows the landings: each is an inelastic exchange
    of the pivot (angular momentum about the new edge conserved, Housner's rocking block), which
    multiplies the kinetic energy by (J + m r_+.r_-)^2 / (J_0+ J_0-) <= 1 (r_+-: the CoM from
    each edge); mu = 1 - max(K_1 / B_1, K_2 / B_2) over the next two excursions (the later ones
    carry less energy to the same sides).  That is the exact admissible set of the Fig. 12
    model.  Its boundary agrees with the paper's for outward motion towards the smaller barrier
    and differs elsewhere, either way (the landing also takes energy away).  If the flat foot
    is no equilibrium (the CoM not strictly between the edges), there is no admissible region
    and mu = -inf everywhere.

    *A gait that is not very slow* (:class:`EquivalentModel` ``accel``, ``moment``): the paper
    takes the ideal synergy of a very slow gait, where the CoM must lie over the foot.  In the
    synthesized gaits it does not (level gait, single support: 6-7 cm from N towards the other
    foot, 2-3 cm beyond the inner pads), the ZMP being kept on the foot by the CoM's
    acceleration.  The frozen model can keep the programmed inertial forces as well: the
    apparent field g - a_c and the moment dL_G/dt . n of the instant.  Its flat foot then
    stands exactly when the eq. 82 model does.

Fig. 15, eqs. 75-82: the dynamic equivalent model (:class:`TippingProgram`)
    The stick of length l_r at the angle alpha_r (eq. 76) follows the CoM of the synergy
    relative to the foot, and carries the inertia J_r; the foot turns by xi.  Eq. 82,

        [J_r + m (y_m^2 + z_m^2)] xi'' = m (z_m A_y - y_m A_z) - m g y_m - J_r alpha_r'',

    with y_m, z_m of eq. 78 and A_y, A_z of eq. 80, is the moment balance about the supporting
    edge.  J_r is held constant over the half step at its value at the start of the half step,
    as the paper does ("changes stepwise at the beginning of each step").  Two readings of J_r
    (:func:`tipping_program`, ``inertia``):

    * ``'composite'`` (default): J_r is the composite (locked) inertia of the biped about its CoM
      and the normal n, and the internal term J_r alpha_r'' is the biped's own rate of
      centroidal angular momentum dL_G/dt . n along the synergy (from the MuJoCo model).  Then
      the model's ZMP along the nominal synergy is the biped's, and the foot stays flat wherever
      the biped's does.
    * ``'eq77'``: the paper's J_r of eq. 77, the inertia for which the nominal motion is the
      equilibrium of eq. 82 with the ZMP at N, and the term J_r alpha_r'' with alpha_r'' of the
      relations after eq. 82.  Eq. 77 divides by alpha_r'', so J_r can come out huge or negative
      at the instant it is taken; that is refused.

Eqs. 83-84, Fig. 16-17: the dynamic stability margin (:func:`simulate_tipping`)
    From an initial perturbation (xi_0, xi_0') at t_0 in single support, eq. 82 is integrated
    (scipy ``solve_ivp``) on the edge q = sign xi until one of:

    * xi > 0 and the CoM passes over the edge outwards, y_m <= 0 with y_m' < 0 (eq. 83):
      overturned, unstable;
    * the other foot (its pad spheres, carried along by the tipping) touches the ground at T*
      (either side; in the frontal plane only xi < 0 brings it down): eq. 84 decides, stable iff
      (1) T* >= (1 - delta_1) T, the contact comes at most delta_1 T early (T, T* measured from
      the start of the half step; T its nominal duration), and (2) E_k* = J* xi'(T*)^2 / 2 <=
      delta_2 E*, with J* the model's inertia about the contact point and E* the potential
      energy barrier E_p*(+) - E_p(0) of the frozen model at T* (the unsupported side, where the
      energy left after the contact can still overturn the biped);
    * xi returns to 0: the foot lands flat and the model rocks on to the other edge, with the
      angular momentum about the new edge conserved (as in ``rule='impacts'``).  A flat foot
      stays flat as long as the model's moment at xi = 0 presses both edges to the ground, i.e.
      its ZMP lies between the edges, and starts to tip when it no longer does;
    * the end of the half step, t_contact, the other leg's nominal contact: with the foot flat,
      stable ('nominal contact'); tipped towards the other leg, that leg lands now and eq. 84
      decides; tipped outwards (xi > 0), the paper's criterion for that side, eq. 83, has not
      fired within the step: stable ('survived', also the verdict for a program without an
      other foot).  Beyond the step the paper has no model; ``t_max`` > t_contact continues
      the run with the configuration frozen at its last sample (no internal motion, gravity
      alone) until eq. 83, or until xi returns to 0, which is then the other foot's late
      contact, judged by eq. 84, or until t_max (undecided, unstable).  That frozen tail is
      crude: at the end of the step the CoM is on its way to the other foot;
    * |xi| reaches 60 degrees: fell, unstable.

    :func:`stability_map` runs this over a grid of (xi_0, xi_0'): the result of Fig. 17.

Misprints (the equations as printed; see docs/equations.md, misprints 23-28)
    * eq. 69 has "sign zeta" for sign xi, eq. 84 "xi'_zeta(T*)" for xi'(T*);
    * eq. 77: the mass multiplies both terms, and the second term has the wrong sign: the moment
      equation is J_r alpha_r'' = m [y_c'' z_c - (z_c'' + g) y_c].  Derivation: at rest on the
      edge (xi = xi' = xi'' = 0, l_1 = 0) eq. 82 itself reads 0 = m (z A_y - y A_z) - m g y -
      J_r alpha_r'' with A_y = y_c'', A_z = z_c'', and the moment of gravity and of the inertial
      force -m (y_c'', z_c'' + g) about N is m [z_c y_c'' - y_c (z_c'' + g)]; the relative sign
      of the two terms is that of a cross product and does not depend on the orientation of the
      axes;
    * eqs. 79-81: "xi^2" stands for xi'' where it multiplies y_m, z_m or appears in M, and for
      xi'^2 inside A_y, A_z; l_2'' in eq. 80 is l_r'';
    * after eq. 82: l_r' = (z_c z_c' + y_c y_c')/l_r (no asterisk), and the first bracket of
      alpha_r'' is (l_r'' cos alpha_r - l_r' alpha_r' sin alpha_r - y_c'');
    * eq. 83 writes y_c, y_c' for y_m, y_m' of eq. 78, the CoM relative to the supporting edge
      (relative to the stick's base the condition would not mean overturning), and eq. 84 (1),
      printed T* = (1 - delta_1) T, is the condition T* >= (1 - delta_1) T;
    * the text swaps Figs. 13 and 14 (by caption, Fig. 14 holds the E_p(xi) graphs).

Command line: ``python -m biped_control.synthesis.stability --synergy FILE --out DIR`` plots
Fig. 14's region, Fig. 17's map and the margin along the synergy (:func:`main`).
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
import json
import math
from pathlib import Path
import sys
from typing import Sequence

import numpy as np
from scipy.integrate import solve_ivp

PLANES = ('frontal', 'sagittal')
EDGE_SOURCES = ('pads', 'outline')
INERTIA_MODES = ('composite', 'eq77')
RULES = ('paper', 'impacts')
#: Outcomes of :func:`simulate_tipping`, in the order of the codes of :func:`stability_map`.
OUTCOMES = ('nominal contact', 'contact', 'survived', 'overturned', 'early contact',
            'hard contact', 'fell', 'undecided')
STABLE_OUTCOMES = ('nominal contact', 'contact', 'survived')
FALL_ANGLE = math.radians(60.0)
_Z = np.array([0.0, 0.0, 1.0])


def _sign(side: float) -> int:
    if side > 0:
        return 1
    if side < 0:
        return -1
    raise ValueError('side must be +1 (xi > 0) or -1 (xi < 0)')


# ---------------------------------------------------------------------------- geometry
def plane_axes(plane: str, anchor: str = 'l') -> tuple[np.ndarray, np.ndarray]:
    """Return (u, n): the world directions of the plane's horizontal axis and of its normal.

    Positive xi turns about n = u x z (module docstring).  Frontal: u points from the anchor
    foot to the other foot (-y for a left anchor); sagittal: u = +x.
    """
    if anchor not in ('l', 'r'):
        raise ValueError(f"anchor must be 'l' or 'r', got {anchor!r}")
    if plane == 'frontal':
        u = np.array([0.0, -1.0 if anchor == 'l' else 1.0, 0.0])
    elif plane == 'sagittal':
        u = np.array([1.0, 0.0, 0.0])
    else:
        raise ValueError(f'plane must be one of {PLANES}, got {plane!r}')
    return u, np.cross(u, _Z)


def foot_edges(params, plane: str, source: str = 'pads') -> tuple[float, float]:
    """Return (l1_pos, l1_neg): the distances of the two tipping edges from N (Figs. 12, 15).

    xi > 0 pivots on the edge at u = -l1_pos, xi < 0 on the edge at u = +l1_neg.  ``params`` is
    a :class:`biped_control.params.BipedParams`.  ``source='pads'`` (default): the transducer
    pads of Fig. 9, the foot's only contacts (frontal (s, s), sagittal (d1, d2): heel pad A,
    toe line B-C); ``'outline'``: the foot box (frontal half the foot width, sagittal the heel
    and the toe tip).
    """
    td = params.transducers
    if plane not in PLANES:
        raise ValueError(f'plane must be one of {PLANES}, got {plane!r}')
    if source == 'pads':
        if plane == 'frontal':
            return float(td.s), float(td.s)
        return float(td.d1), float(td.d2)
    if source == 'outline':
        if plane == 'frontal':
            w = 0.5 * float(params.foot_width)
            return w, w
        heel_x = -params.heel_behind_ankle * params.foot_length      # foot frame, ankle origin
        toe_x = heel_x + params.foot_length
        n_x = td.n_ahead_of_ankle
        return float(n_x - heel_x), float(toe_x - n_x)
    raise ValueError(f'source must be one of {EDGE_SOURCES}, got {source!r}')


# ---------------------------------------------------------------------------- Fig. 12
@dataclass(frozen=True)
class EquivalentModel:
    """The simplest system with a foot (Fig. 12): a body (m, J) on a massless foot (eqs. 68-74).

    ``l2``, ``alpha``: the CoM at l_2 (cos alpha, sin alpha) from the foot's base point N in the
    (u, h) plane (eq. 76); ``l1 = (l1_pos, l1_neg)``: the edges at u = -l1_pos (the pivot for
    xi > 0) and u = +l1_neg (for xi < 0); ``inertia``: J about the CoM and the plane's normal.
    Angle arguments accept arrays.  ``side`` is +1 (xi > 0) or -1 (xi < 0).

    ``accel`` = (a_u, a_h) and ``moment`` M (default 0: the paper's model) freeze the inertial
    forces of the programmed motion as well, for a gait that is not very slow: the body then
    sits in the uniform apparent field g - a and carries the constant moment -M (M = dL_G/dt,
    the J_r alpha_r'' of eq. 82), so that its potential is V = m [a_u u_G + (g + a_h) h_G] +
    M xi, which is eq. 68 when a = 0 and M = 0.  The flat foot then stands exactly when the
    ZMP of the frozen motion lies between the edges, the condition of eq. 82 at xi = 0.
    """

    mass: float
    inertia: float
    l2: float
    alpha: float
    l1: tuple
    gravity: float = 9.81
    accel: tuple = (0.0, 0.0)
    moment: float = 0.0

    def __post_init__(self):
        """Check the parameters."""
        vals = (self.mass, self.inertia, self.l2, self.alpha, *self.l1, self.gravity,
                *self.accel, self.moment)
        if len(self.l1) != 2 or len(self.accel) != 2 or not all(math.isfinite(v) for v in vals):
            raise ValueError('EquivalentModel: l1 and accel must be pairs and every value finite')
        if self.mass <= 0 or self.inertia < 0 or self.l2 <= 0 or self.gravity <= 0:
            raise ValueError('EquivalentModel: need mass > 0, inertia >= 0, l2 > 0, gravity > 0')
        if not 0.0 < self.alpha < math.pi:
            raise ValueError(f'EquivalentModel: the CoM must lie above the ground '
                             f'(0 < alpha < pi), got alpha = {self.alpha}')
        if min(self.l1) < 0:
            raise ValueError(f'EquivalentModel: l1 must be >= 0, got {self.l1}')
        if self.gravity + self.accel[1] <= 0:
            raise ValueError('EquivalentModel: the apparent field g + a_h must point down')

    # -- geometry
    @property
    def com(self) -> np.ndarray:
        """Return the CoM (u_c, h_c) relative to N with the foot flat."""
        return self.l2 * np.array([math.cos(self.alpha), math.sin(self.alpha)])

    def pivot(self, side: int) -> float:
        """Return u of the edge the foot turns about on ``side``."""
        return -float(self.l1[0]) if _sign(side) > 0 else float(self.l1[1])

    def lever(self, side: int) -> np.ndarray:
        """Return the CoM relative to the pivot of ``side``, foot flat (the r of eq. 71)."""
        return self.com - np.array([self.pivot(side), 0.0])

    def _l1_of(self, xi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        q = np.where(xi >= 0.0, 1.0, -1.0)
        return q, np.where(xi >= 0.0, self.l1[0], self.l1[1])

    def height(self, xi) -> np.ndarray:
        """Return z_m, the height of the CoM above the ground (eq. 69, misprint 23 corrected).

        z_m = l_2 sin(alpha + xi) + l_1 sin(xi) sign(xi), l_1 of the side of xi.
        """
        xi = np.asarray(xi, dtype=float)
        q, l1 = self._l1_of(xi)
        return self.l2 * np.sin(self.alpha + xi) + q * l1 * np.sin(xi)

    def horizontal(self, xi, side: int | None = None) -> np.ndarray:
        """Return y_m, the CoM's horizontal distance from the pivot (eq. 78, alpha frozen).

        At xi = 0 the pivot is that of ``side`` (default: +1).
        """
        xi = np.asarray(xi, dtype=float)
        q, l1 = self._l1_of(xi if side is None else np.where(xi == 0, _sign(side), xi))
        return q * l1 * np.cos(xi) + self.l2 * np.cos(self.alpha + xi)

    def potential_energy(self, xi) -> np.ndarray:
        """Return E_p = m g z_m (eq. 68); with a frozen field, V of the class docstring.

        Measured from the ground level of the edges; u_G from N.
        """
        xi = np.asarray(xi, dtype=float)
        q, l1 = self._l1_of(xi)
        u = -q * l1 + q * l1 * np.cos(xi) + self.l2 * np.cos(self.alpha + xi)
        h = self.height(xi)
        a_u, a_h = self.accel
        return self.mass * (a_u * u + (self.gravity + a_h) * h) + self.moment * xi

    @property
    def upright_energy(self) -> float:
        """Return E_p(0)."""
        return float(self.potential_energy(0.0))

    def pivot_inertia(self, side: int) -> float:
        """Return J_0 = J + m (y_m^2 + z_m^2), the inertia about the pivot of ``side`` (eq. 71).

        The distance of the CoM from the edge does not change as the rigid body turns.
        """
        r = self.lever(side)
        return float(self.inertia + self.mass * (r @ r))

    def _sides(self, xi, xi_dot) -> np.ndarray:
        xi = np.asarray(xi, dtype=float)
        xd = np.asarray(xi_dot, dtype=float)
        return np.where(xi > 0, 1, np.where(xi < 0, -1, np.where(xd < 0, -1, 1)))

    def kinetic_energy(self, xi, xi_dot) -> np.ndarray:
        """Return E_k = J_0 xi'^2 / 2 (eq. 70), J_0 of the edge the foot turns about."""
        s = self._sides(xi, xi_dot)
        j0 = np.where(s > 0, self.pivot_inertia(1), self.pivot_inertia(-1))
        return 0.5 * j0 * np.asarray(xi_dot, dtype=float) ** 2

    # -- eqs. 72-74
    def _slope0(self, side: int) -> float:
        """Return dE_p/dxi at xi = 0 on ``side`` (m g y_m without a field)."""
        r = self.lever(side)
        a_u, a_h = self.accel
        return self.mass * ((self.gravity + a_h) * r[0] - a_u * r[1]) + self.moment

    def stands(self) -> bool:
        """Return True if the flat foot is an equilibrium: E_p rises towards both edges.

        Without a field: the CoM lies strictly between the edges; with one, the frozen ZMP.
        """
        return bool(self._slope0(1) > 0 and self._slope0(-1) < 0)

    def critical_angle(self, side: int) -> float:
        """Return xi*, where E_p is maximal on ``side`` (the root of dE_p/dxi, eq. 69).

        Without a field dE_p/dxi = m g y_m = 0: the CoM right above the pivot, tan xi* = r_u / r_h
        (r: CoM from the pivot, foot flat).  With a field, dV/dxi = A cos(gamma + xi + beta) + M
        with A = m |g - a| |r|, gamma the angle of r and beta that of the apparent vertical, so
        xi* = arccos(-M / A) - gamma - beta.  If E_p falls from xi = 0 on that side, xi* = 0.
        """
        s = _sign(side)
        if s * self._slope0(s) <= 0:
            return 0.0
        r = self.lever(s)
        a_u, a_h = self.accel
        ge = math.hypot(a_u, self.gravity + a_h)
        amp = self.mass * ge * math.hypot(r[0], r[1])
        beta = math.atan2(a_u, self.gravity + a_h)
        gamma = math.atan2(r[1], r[0])
        x = math.acos(min(1.0, max(-1.0, -self.moment / amp))) - gamma - beta
        return float(x) if s * x > 0 else 0.0

    def critical_energy(self, side: int) -> float:
        """Return E_p* = E_p(xi*) of ``side`` (the maximum before eq. 72)."""
        return float(self.potential_energy(self.critical_angle(side)))

    def barrier(self, side: int) -> float:
        """Return B = E_p* - E_p(0) of ``side``: the energy a perturbation may bring (eq. 72)."""
        return self.critical_energy(side) - self.upright_energy

    def energy_margin(self, xi, side: int | None = None) -> np.ndarray:
        """Return E_p* - E_p(xi), the kinetic energy still admissible at xi (eq. 73).

        E_p* is that of the side of xi (at xi = 0: of ``side``, default +1).
        """
        xi = np.asarray(xi, dtype=float)
        s = np.where(xi > 0, 1, np.where(xi < 0, -1, 1 if side is None else _sign(side)))
        e_star = np.where(s > 0, self.critical_energy(1), self.critical_energy(-1))
        return e_star - self.potential_energy(xi)

    def critical_rate(self, xi, side: int | None = None) -> np.ndarray:
        """Return the largest admissible |xi'| at xi: sqrt(2 (E_p* - E_p(xi)) / J_0) (eq. 74).

        The closed region of Figs. 13-14 is |xi'| <= this; NaN beyond the critical angle (and
        everywhere if the model does not stand).  At xi = 0 the side is ``side`` (default +1).
        """
        xi = np.asarray(xi, dtype=float)
        s = np.where(xi > 0, 1, np.where(xi < 0, -1, 1 if side is None else _sign(side)))
        j0 = np.where(s > 0, self.pivot_inertia(1), self.pivot_inertia(-1))
        xs = np.where(s > 0, self.critical_angle(1), self.critical_angle(-1))
        de = self.energy_margin(xi, side)
        inside = (np.abs(xi) <= np.abs(xs)) & (de >= 0) & self.stands()
        return np.where(inside, np.sqrt(np.maximum(de, 0.0) * 2.0 / j0), np.nan)

    def admissible(self, xi, xi_dot) -> np.ndarray:
        """Return eq. 72, E_k + E_p <= E_p*, within the closed region (margin >= 0, paper)."""
        return self.margin(xi, xi_dot, 'paper') >= 0.0

    def landing_ratio(self, side: int) -> float:
        """Return xi'+ / xi'- when the foot, turning on ``side``, lands and pivots on the other.

        The angular momentum about the new edge is conserved through the inelastic landing:
        (J + m r_old . r_new) xi'- = (J + m |r_new|^2) xi'+.  Clipped at 0 (a foot wider than
        the body is tall would stop dead rather than bounce back).
        """
        ro, rn = self.lever(side), self.lever(-_sign(side))
        return max(0.0, float((self.inertia + self.mass * (ro @ rn))
                              / (self.inertia + self.mass * (rn @ rn))))

    def landing_energy_factor(self, side: int) -> float:
        """Return the factor by which the kinetic energy drops when landing from ``side``."""
        s = _sign(side)
        return self.landing_ratio(s) ** 2 * self.pivot_inertia(-s) / self.pivot_inertia(s)

    def margin(self, xi, xi_dot, rule: str = 'paper') -> np.ndarray:
        """Return the stability margin mu of the state (xi, xi') (eqs. 72-73).

        1 at rest upright, 0 on the boundary, negative outside.  ``rule='paper'``: the barrier of
        the side of xi, mu = 1 - (E - E_p(0)) / B, eqs. 72-74 as printed; ``'impacts'``: the
        exact admissible set with the landings on the other edge (module docstring).
        """
        if rule not in RULES:
            raise ValueError(f'rule must be one of {RULES}, got {rule!r}')
        xi = np.asarray(xi, dtype=float)
        xd = np.asarray(xi_dot, dtype=float)
        if not self.stands():
            return np.full(np.broadcast(xi, xd).shape, -np.inf)
        s = self._sides(xi, xd)
        b = np.where(s > 0, self.barrier(1), self.barrier(-1))
        xs = np.where(s > 0, self.critical_angle(1), self.critical_angle(-1))
        ep = self.potential_energy(xi) - self.upright_energy
        ek = self.kinetic_energy(xi, xd)
        inside = np.abs(xi) <= np.abs(xs)
        mirrored = 1.0 - (2.0 * b - ep + ek) / b        # beyond the hump, reflected
        if rule == 'paper':
            return np.where(inside, 1.0 - (ep + ek) / b, mirrored)
        # rule 'impacts': the next two excursions, the second after the landing
        k = ep + ek
        bo = np.where(s > 0, self.barrier(-1), self.barrier(1))
        f_s = np.where(s > 0, self.landing_energy_factor(1), self.landing_energy_factor(-1))
        f_o = np.where(s > 0, self.landing_energy_factor(-1), self.landing_energy_factor(1))
        k1 = k * f_s
        outward = (s * xd > 0) | (xd == 0)
        after = 1.0 - np.maximum(k1 / bo, k1 * f_o / b)   # the landing and the next one
        mu = np.where(inside, np.where(outward, np.minimum(1.0 - k / b, after), after),
                      np.where(outward, mirrored, np.where(k <= b, k / b - 1.0, after)))
        return np.where((xi == 0) & (xd == 0), 1.0, mu)

    def overturns(self, xi, xi_dot) -> np.ndarray:
        """Return True where the state overturns the Fig. 12 model (exact, with the landings)."""
        return self.margin(xi, xi_dot, 'impacts') < 0.0


def equivalent_model(mass: float, com: Sequence[float], inertia: float,
                     l1: Sequence[float], gravity: float = 9.81,
                     accel: Sequence[float] = (0.0, 0.0), moment: float = 0.0
                     ) -> EquivalentModel:
    """Return the Fig. 12 model of a body of ``mass`` with its CoM at ``com`` = (u_c, h_c).

    ``com`` is relative to the foot's base point N in the plane, ``inertia`` the centroidal
    inertia about the plane's normal, ``l1`` = (l1_pos, l1_neg) the edges (:func:`foot_edges`).
    l_2 and alpha follow from eq. 76: l_2 = |com|, alpha = atan2(h_c, u_c).  ``accel``,
    ``moment``: the frozen inertial field (:class:`EquivalentModel`; default none, the paper's).
    """
    u, h = (float(v) for v in com)
    return EquivalentModel(float(mass), float(inertia), math.hypot(u, h), math.atan2(h, u),
                           (float(l1[0]), float(l1[1])), float(gravity),
                           (float(accel[0]), float(accel[1])), float(moment))


# ---------------------------------------------------------------------------- eqs. 75-77
def stick_kinematics(com, dcom, ddcom) -> tuple[np.ndarray, ...]:
    """Return (l_r, l_r', l_r'', alpha_r, alpha_r', alpha_r'') from the CoM (relations after 82).

    ``com``, ``dcom``, ``ddcom``: (..., 2) arrays (y_c, z_c) = (u_c, h_c) relative to the stick's
    base N and their derivatives (eq. 75).  As printed after eq. 82, misprint 26 corrected:
    l_r = |c|, alpha_r = arccos(y_c / l_r), l_r' = (z_c z_c' + y_c y_c') / l_r,
    alpha_r' = (l_r' cos alpha_r - y_c') / (l_r sin alpha_r), l_r'' = (z_c'^2 + y_c'^2 +
    z_c z_c'' + y_c y_c'' - l_r'^2) / l_r and alpha_r'' the quotient rule applied to alpha_r'.
    """
    c, dc, ddc = (np.asarray(x, dtype=float) for x in (com, dcom, ddcom))
    y, z = c[..., 0], c[..., 1]
    yd, zd = dc[..., 0], dc[..., 1]
    ydd, zdd = ddc[..., 0], ddc[..., 1]
    lr = np.hypot(y, z)
    a = np.arccos(np.clip(y / lr, -1.0, 1.0))
    dl = (z * zd + y * yd) / lr
    ddl = (zd ** 2 + yd ** 2 + z * zdd + y * ydd - dl ** 2) / lr
    sa, ca = np.sin(a), np.cos(a)
    num = dl * ca - yd
    da = num / (lr * sa)
    dda = ((ddl * ca - dl * da * sa - ydd) * lr * sa
           - num * (dl * sa + lr * da * ca)) / (lr * sa) ** 2
    return lr, dl, ddl, a, da, dda


def eq77_inertia(mass: float, com, ddcom, alpha_ddot, gravity: float = 9.81) -> np.ndarray:
    """Return J_r of eq. 77, misprint 24 corrected: m [y_c'' z_c - (z_c'' + g) y_c] / alpha_r''.

    The inertia for which eq. 82 holds with xi = 0 along the nominal motion, i.e. with the ZMP at
    the stick's base N.  Infinite where alpha_r'' = 0.
    """
    c, ddc = np.asarray(com, dtype=float), np.asarray(ddcom, dtype=float)
    mom = mass * (ddc[..., 0] * c[..., 1] - (ddc[..., 1] + gravity) * c[..., 0])
    with np.errstate(divide='ignore', invalid='ignore'):
        return mom / np.asarray(alpha_ddot, dtype=float)


# ---------------------------------------------------------------------------- from the model
@dataclass(frozen=True)
class PlaneKinematics:
    """The synergy's CoM, inertia and other foot in the plane of a tipping (eqs. 75-77).

    Arrays per sample (first axis): ``com``, ``dcom``, ``ddcom`` (n, 2): the CoM (u, h) relative
    to the anchor's footprint N and its derivatives; ``inertia`` (n,): the composite inertia of
    the biped about its CoM and the plane's normal n; ``moment`` (n,): dL_G/dt . n, the rate of
    the centroidal angular momentum; ``pads`` (n, 3, 2): the centres of the other foot's pads
    A, B, C in (u, h); ``anchor`` (n,) 0 left / 1 right; ``single`` (n,): the other foot swings.
    """

    t: np.ndarray
    plane: str
    anchor: np.ndarray
    single: np.ndarray
    com: np.ndarray
    dcom: np.ndarray
    ddcom: np.ndarray
    inertia: np.ndarray
    moment: np.ndarray
    pads: np.ndarray
    mass: float
    gravity: float
    pad_radius: float


class _Sampler:
    """Place the biped with ZmpDynamics and read what the stick model needs (one sample)."""

    def __init__(self, bm):
        import mujoco
        from .zmp import ZmpDynamics
        self.mj = mujoco
        self.bm = bm
        self.zd = ZmpDynamics(bm)
        m = self.zd.m
        self.root = bm.body['pelvis']
        self.pad_site = {sd: [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, f'{sd}_site_{nm}')
                              for nm in 'ABC'] for sd in 'lr'}
        self.mass = self.zd.total_mass
        self.g = -float(self.zd.gravity[2])
        self.gvec = np.array(self.zd.gravity)

    def sample(self, phi, dphi, ddphi, anchor: str, anchor_pos, pivot: str, plane: str):
        """Return (c, v, a, inertia, moment, pads) in the plane for one state of the synergy."""
        mj, zd = self.mj, self.zd
        m, d = zd.m, zd.data
        zd.place(phi, dphi, ddphi, anchor, anchor_pos, pivot)
        u, n = plane_axes(plane, anchor)
        c = np.array(d.subtree_com[self.root])
        mj.mj_subtreeVel(m, d)
        v = np.array(d.subtree_linvel[self.root])
        F, _ = zd.ground_wrench()
        a = F / self.mass + self.gvec                      # F = M (a_c - g)
        moment = float(zd.moment_about(c) @ n)             # ground moment about the CoM = dL_G/dt
        r = d.xipos[1:] - c
        mass = m.body_mass[1:]
        R = d.ximat[1:].reshape(-1, 3, 3)
        Rn = np.einsum('bji,j->bi', R, n)                  # n in each body's principal frame
        inertia = float(np.sum(np.einsum('bi,bi->b', Rn * m.body_inertia[1:], Rn))
                        + np.sum(mass * (np.einsum('bi,bi->b', r, r) - (r @ n) ** 2)))
        N = np.asarray(anchor_pos, dtype=float)
        other = 'r' if anchor == 'l' else 'l'
        pw = d.site_xpos[self.pad_site[other]] - N
        pads = np.stack([pw @ u, pw[:, 2]], axis=1)
        return (np.array([(c - N) @ u, c[2] - N[2]]), np.array([v @ u, v[2]]),
                np.array([a @ u, a[2]]), inertia, moment, pads)


def _pivot_of(code: int) -> str:
    from ..synergy_file import CONTACT_NAMES
    return CONTACT_NAMES.get(int(code), 'flat')


def _swing_code() -> int:
    from ..synergy_file import CONTACT_CODES
    return CONTACT_CODES['swing']


def synergy_kinematics(syn, bm, plane: str = 'frontal', index=None) -> PlaneKinematics:
    """Return the :class:`PlaneKinematics` of the synergy ``syn`` at its samples (eq. 75).

    Each sample is placed with :meth:`synthesis.zmp.ZmpDynamics.place` (the anchor foot in
    its contact phase, its footprint at ``anchor_pos``); the CoM is MuJoCo's ``subtree_com``,
    its velocity ``subtree_linvel`` and its acceleration the required ground force / M + g.
    ``index`` selects samples (default all).  Uses syn.t, phi, dphi, ddphi, anchor,
    anchor_pos, contact.
    """
    if plane not in PLANES:
        raise ValueError(f'plane must be one of {PLANES}, got {plane!r}')
    sp = _Sampler(bm)
    idx = np.arange(len(syn.t)) if index is None else np.atleast_1d(np.asarray(index))
    rows = [sp.sample(syn.phi[i], syn.dphi[i], syn.ddphi[i], 'lr'[int(syn.anchor[i])],
                      syn.anchor_pos[i], _pivot_of(syn.contact[i, 0]), plane) for i in idx]
    cols = [np.array([r[k] for r in rows]) for k in range(6)]
    return PlaneKinematics(
        t=np.asarray(syn.t, dtype=float)[idx], plane=plane,
        anchor=np.asarray(syn.anchor)[idx].astype(int),
        single=np.asarray(syn.contact)[idx, 1] == _swing_code(),
        com=cols[0], dcom=cols[1], ddcom=cols[2], inertia=cols[3], moment=cols[4],
        pads=cols[5], mass=sp.mass, gravity=sp.g,
        pad_radius=float(bm.params.transducers.radius))


def pose_model(bm, coords: Sequence[float], plane: str = 'frontal', anchor: str = 'l',
               anchor_pos: Sequence[float] = (0.0, 0.0, 0.0), pivot: str = 'flat',
               edges: str = 'pads') -> EquivalentModel:
    """Return the Fig. 12 model of the biped standing still on ``anchor`` in the pose ``coords``.

    ``coords`` are the 8 internal coordinates (model.COORDS); m is the total mass, J the
    composite inertia about the CoM and the plane's normal, l_2 and alpha from the CoM relative
    to the footprint N (eqs. 75-76).
    """
    sp = _Sampler(bm)
    z = np.zeros(8)
    c, _, _, inertia, _, _ = sp.sample(np.asarray(coords, dtype=float), z, z, anchor,
                                       anchor_pos, pivot, plane)
    return equivalent_model(sp.mass, c, inertia, foot_edges(bm.params, plane, edges), sp.g)


@dataclass(frozen=True)
class MarginAlongSynergy:
    """Eqs. 68-74 frozen at every sample of a synergy (:func:`margin_along_synergy`).

    Per sample: ``com`` (u_c, h_c) from N, ``l2``, ``alpha`` (eq. 76), ``inertia`` J, ``stands``
    (the flat foot is an equilibrium of the frozen model), and per side (columns: xi > 0,
    xi < 0) the ``critical_angle`` xi*, the ``barrier`` E_p* - E_p(0) and the ``critical_rate``
    sqrt(2 B / J_0) at xi = 0 (eq. 74): a state (0, xi') moving towards that side stays below
    its hump iff |xi'| <= it.  ``single`` marks single support: in double support the biped
    stands on both feet and the one-foot model does not apply.  ``field``: 'gravity' (the
    paper's model of a very slow gait) or 'inertial' (``accel``, ``moment`` frozen as well).
    """

    t: np.ndarray
    plane: str
    field: str
    anchor: np.ndarray
    single: np.ndarray
    com: np.ndarray
    l2: np.ndarray
    alpha: np.ndarray
    inertia: np.ndarray
    accel: np.ndarray
    moment: np.ndarray
    stands: np.ndarray
    critical_angle: np.ndarray
    barrier: np.ndarray
    critical_rate: np.ndarray
    mass: float
    l1: tuple
    gravity: float

    def model(self, k: int) -> EquivalentModel:
        """Return the Fig. 12 model of sample ``k``."""
        return EquivalentModel(self.mass, float(self.inertia[k]), float(self.l2[k]),
                               float(self.alpha[k]), self.l1, self.gravity,
                               (float(self.accel[k, 0]), float(self.accel[k, 1])),
                               float(self.moment[k]))


FIELDS = ('gravity', 'inertial')


def margin_along_synergy(syn, bm, plane: str = 'frontal', edges: str = 'pads',
                         field: str = 'gravity') -> MarginAlongSynergy:
    """Return the energy margin of Figs. 12-14 at each sample of the synergy (eqs. 68-76).

    Frozen coefficients (the paper's footnote): at each sample the biped is the Fig. 12 body
    with its total mass, its composite inertia and its CoM relative to the anchor's footprint
    (``field='gravity'``, the paper's very slow gait).  ``field='inertial'`` freezes the CoM's
    programmed acceleration and the rate of the centroidal angular momentum too
    (:class:`EquivalentModel`): the margin of the gait as it is walked.  A barrier 0 (critical
    angle 0, rate 0) means the foot tips towards that side at once.
    """
    if field not in FIELDS:
        raise ValueError(f'field must be one of {FIELDS}, got {field!r}')
    kin = synergy_kinematics(syn, bm, plane)
    l1 = foot_edges(bm.params, plane, edges)
    n = len(kin.t)
    accel = kin.ddcom if field == 'inertial' else np.zeros((n, 2))
    moment = kin.moment if field == 'inertial' else np.zeros(n)
    xs, bar, rate = np.zeros((n, 2)), np.zeros((n, 2)), np.zeros((n, 2))
    stands = np.zeros(n, dtype=bool)
    for k in range(n):
        mdl = equivalent_model(kin.mass, kin.com[k], kin.inertia[k], l1, kin.gravity, accel[k],
                               moment[k])
        stands[k] = mdl.stands()
        for j, s in enumerate((1, -1)):
            xs[k, j] = mdl.critical_angle(s)
            bar[k, j] = max(mdl.barrier(s), 0.0)
            rate[k, j] = math.sqrt(2.0 * bar[k, j] / mdl.pivot_inertia(s))
    return MarginAlongSynergy(
        t=kin.t, plane=plane, field=field, anchor=kin.anchor, single=kin.single, com=kin.com,
        l2=np.hypot(kin.com[:, 0], kin.com[:, 1]), alpha=np.arctan2(kin.com[:, 1], kin.com[:, 0]),
        inertia=kin.inertia, accel=np.asarray(accel), moment=np.asarray(moment), stands=stands,
        critical_angle=xs, barrier=bar, critical_rate=rate, mass=kin.mass, l1=l1,
        gravity=kin.gravity)


# ---------------------------------------------------------------------------- Fig. 15
class TippingProgram:
    """The equivalent biped model of Fig. 15 over one half step (eqs. 75-82).

    ``t`` (n,) increasing sample times from ``t_start`` (the anchor's heel strike) to
    ``t_contact`` (the nominal contact of the other leg, the end of the half step); ``com``,
    ``dcom``, ``ddcom`` (n, 2): the CoM relative to N and its derivatives; ``moment`` (n,):
    the internal term J_r alpha_r'' of eq. 82 (default: J_r alpha_r'' with alpha_r'' from the
    CoM); ``inertia``: J_r, constant; ``pads`` (n, k, 2) or None: the other foot's pad centres
    (spheres of ``pad_radius``), None if no other foot is modelled (the run then ends at
    ``t_contact``, stable unless it overturned or fell).  Between samples everything is
    interpolated linearly; from the last sample on the configuration is frozen there.
    """

    def __init__(self, t, com, dcom, ddcom, mass: float, inertia: float, l1: Sequence[float],
                 gravity: float = 9.81, moment=None, pads=None, pad_radius: float = 0.0,
                 t_start: float | None = None, t_contact: float | None = None):
        """Tabulate the stick (l_r, alpha_r and derivatives) and check the inputs."""
        self.t = np.asarray(t, dtype=float)
        self.com = np.asarray(com, dtype=float)
        self.dcom = np.asarray(dcom, dtype=float)
        self.ddcom = np.asarray(ddcom, dtype=float)
        n = len(self.t)
        if n < 2 or np.any(np.diff(self.t) <= 0):
            raise ValueError('TippingProgram: t must hold at least 2 increasing times')
        for name, arr in (('com', self.com), ('dcom', self.dcom), ('ddcom', self.ddcom)):
            if arr.shape != (n, 2):
                raise ValueError(f'TippingProgram: {name} must have shape ({n}, 2)')
        if mass <= 0 or not math.isfinite(inertia) or len(l1) != 2 or min(l1) < 0:
            raise ValueError('TippingProgram: need mass > 0, a finite J_r, l1 = two edges >= 0')
        if np.any(self.com[:, 1] <= 0):
            raise ValueError('TippingProgram: the CoM must stay above the ground')
        self.mass, self.inertia, self.gravity = float(mass), float(inertia), float(gravity)
        self.l1 = (float(l1[0]), float(l1[1]))
        lr, dl, ddl, a, da, dda = stick_kinematics(self.com, self.dcom, self.ddcom)
        mom = self.inertia * dda if moment is None else np.asarray(moment, dtype=float)
        if mom.shape != (n,):
            raise ValueError(f'TippingProgram: moment must have shape ({n},)')
        self.pads = None if pads is None else np.asarray(pads, dtype=float)
        if self.pads is not None and (self.pads.ndim != 3 or self.pads.shape[0] != n
                                      or self.pads.shape[2] != 2):
            raise ValueError(f'TippingProgram: pads must have shape ({n}, k, 2)')
        self.pad_radius = float(pad_radius)
        self.t_start = float(self.t[0] if t_start is None else t_start)
        self.t_contact = float(self.t[-1] if t_contact is None else t_contact)
        if not self.t_start < self.t_contact:
            raise ValueError('TippingProgram: t_start must come before t_contact')
        # columns: l, l', l'', alpha, alpha', alpha'', internal moment, u_c, h_c, pads...
        cols = [lr, dl, ddl, a, da, dda, mom, self.com[:, 0], self.com[:, 1]]
        if self.pads is not None:
            cols += list(self.pads.reshape(n, -1).T)
        self._tab = np.column_stack(cols)
        frozen = self._tab[-1].copy()
        frozen[[1, 2, 4, 5, 6]] = 0.0                  # no internal motion once frozen
        self._frozen = frozen
        self._dt = np.diff(self.t)

    def row(self, t: float) -> np.ndarray:
        """Return the interpolated table row at t (l, l', l'', a, a', a'', M, u_c, h_c, pads).

        From the last sample on, the frozen row: the last configuration without motion.
        """
        if t >= self.t[-1]:
            return self._frozen
        return self._lerp(t)

    def _lerp(self, t: float) -> np.ndarray:
        i = int(np.searchsorted(self.t, t, side='right')) - 1
        i = min(max(i, 0), len(self.t) - 2)
        w = (t - self.t[i]) / self._dt[i]
        return self._tab[i] + w * (self._tab[i + 1] - self._tab[i])

    def frozen_model(self, t: float) -> EquivalentModel:
        """Return the Fig. 12 model of the configuration at t (inertia J_r)."""
        r = self.row(t)
        return equivalent_model(self.mass, (r[7], r[8]), max(self.inertia, 0.0), self.l1,
                                self.gravity)

    def pivot(self, side: int) -> float:
        """Return u of the edge of ``side`` (as :meth:`EquivalentModel.pivot`)."""
        return -self.l1[0] if _sign(side) > 0 else self.l1[1]

    def pad_heights(self, t: float, xi: float, side: int) -> np.ndarray:
        """Return the heights above the ground of the other foot's pads, the foot tipped by xi."""
        if self.pads is None:
            return np.array([np.inf])
        p = self.row(t)[9:].reshape(-1, 2)
        e = self.pivot(side)
        return (p[:, 0] - e) * math.sin(xi) + p[:, 1] * math.cos(xi) - self.pad_radius


def tipping_acceleration(prog: TippingProgram, t: float, xi: float, xi_dot: float,
                         side: int) -> float:
    """Return xi'' of eq. 82 on the edge of ``side`` (misprints 25-26 corrected).

    y_m = q l_1 cos xi + l_r cos(alpha + xi), z_m = q l_1 sin xi + l_r sin(alpha + xi) (eq. 78),
    A_y = -q l_1 xi'^2 cos xi + l_r'' cos(xi + alpha) - 2 l_r' (alpha' + xi') sin(alpha + xi)
    - l_r alpha'' sin(alpha + xi) - l_r (alpha' + xi')^2 cos(alpha + xi) and A_z likewise
    (eq. 80), so that y_m'' = -z_m xi'' + A_y and z_m'' = y_m xi'' + A_z (eq. 79); then
    [J_r + m (z_m^2 + y_m^2)] xi'' = m (z_m A_y - y_m A_z) - m g y_m - J_r alpha_r'' (eq. 82).
    """
    q = _sign(side)
    r = prog.row(t)
    lr, dl, ddl, a, da, dda, mom = r[:7]
    l1 = prog.l1[0] if q > 0 else prog.l1[1]
    s, c = math.sin(xi), math.cos(xi)
    sa, ca = math.sin(a + xi), math.cos(a + xi)
    w = da + xi_dot
    y = q * l1 * c + lr * ca
    z = q * l1 * s + lr * sa
    ay = -q * l1 * xi_dot ** 2 * c + ddl * ca - 2 * dl * w * sa - lr * dda * sa - lr * w * w * ca
    az = -q * l1 * xi_dot ** 2 * s + ddl * sa + 2 * dl * w * ca + lr * dda * ca - lr * w * w * sa
    m = prog.mass
    return (m * (z * ay - y * az) - m * prog.gravity * y - mom) / (prog.inertia
                                                                   + m * (y * y + z * z))


def _edge_offset(prog: TippingProgram, t: float, xi: float, xi_dot: float,
                 side: int) -> tuple[float, float]:
    """Return (y_m, y_m') of eq. 78 on the edge of ``side``: the CoM from the edge."""
    q = _sign(side)
    lr, dl, _, a, da = prog.row(t)[:5]
    l1 = prog.l1[0] if q > 0 else prog.l1[1]
    y = q * l1 * math.cos(xi) + lr * math.cos(a + xi)
    yd = -q * l1 * math.sin(xi) * xi_dot + dl * math.cos(a + xi) - lr * (da + xi_dot) * math.sin(
        a + xi)
    return y, yd


@dataclass(frozen=True)
class TippingResult:
    """The end of one perturbed motion of eq. 82 (:func:`simulate_tipping`).

    ``outcome`` is one of :data:`OUTCOMES`; ``t``, ``xi``, ``xi_dot``: the final state;
    ``landings``: how often the foot landed flat; ``t_star``, ``contact_energy`` E_k*,
    ``energy_bound`` delta_2 E*: the other leg's contact (eq. 84), None without one.
    """

    stable: bool
    outcome: str
    t: float
    xi: float
    xi_dot: float
    landings: int
    t_star: float | None = None
    contact_energy: float | None = None
    energy_bound: float | None = None


def _landing_ratio(prog: TippingProgram, t: float, side: int) -> float:
    r = prog.row(t)
    c = np.array([r[7], r[8]])
    ro = c - np.array([prog.pivot(side), 0.0])
    rn = c - np.array([prog.pivot(-side), 0.0])
    j = prog.inertia
    return max(0.0, float((j + prog.mass * (ro @ rn)) / (j + prog.mass * (rn @ rn))))


def _contact(prog: TippingProgram, t: float, xi: float, xi_dot: float, side: int,
             delta1: float, delta2: float, landings: int) -> TippingResult:
    """Judge the other leg's contact at T* = t by eq. 84."""
    T = prog.t_contact - prog.t_start
    early = (t - prog.t_start) < (1.0 - delta1) * T
    r = prog.row(t)
    e = prog.pivot(side)
    rot = np.array([[math.cos(xi), -math.sin(xi)], [math.sin(xi), math.cos(xi)]])
    com = rot @ np.array([r[7] - e, r[8]])
    if prog.pads is None:
        dist2 = float(com @ com)
    else:
        p = r[9:].reshape(-1, 2)
        h = (p[:, 0] - e) * math.sin(xi) + p[:, 1] * math.cos(xi)
        k = int(np.argmin(h))
        pt = rot @ np.array([p[k, 0] - e, p[k, 1]]) - np.array([0.0, prog.pad_radius])
        dist2 = float((com - pt) @ (com - pt))
    j_star = prog.inertia + prog.mass * dist2
    ek = 0.5 * j_star * xi_dot ** 2
    bound = delta2 * max(prog.frozen_model(t).barrier(1), 0.0)
    if early:
        outcome = 'early contact'
    elif ek > bound:
        outcome = 'hard contact'
    else:
        outcome = 'contact'
    return TippingResult(outcome == 'contact', outcome, t, xi, xi_dot, landings, t, ek, bound)


#: rad/s^2: a flat foot starts to tip only when eq. 82 drives it harder than this (the ZMP law
#: of Fig. 5 puts the ZMP exactly on the heel or toe edge in phases a and c).
TENDENCY_TOL = 1e-5


def _tendency(prog: TippingProgram, t: float) -> int:
    """Return +1 / -1 if the flat foot starts to tip about an edge at t, else 0."""
    if tipping_acceleration(prog, t, 0.0, 0.0, 1) > TENDENCY_TOL:
        return 1
    if tipping_acceleration(prog, t, 0.0, 0.0, -1) < -TENDENCY_TOL:
        return -1
    return 0


def simulate_tipping(prog: TippingProgram, t0: float, xi0: float, xi_dot0: float,
                     delta1: float = 0.1, delta2: float = 0.1, t_max: float | None = None,
                     rtol: float = 1e-8, atol: float = 1e-10,
                     max_landings: int = 200) -> TippingResult:
    """Integrate the perturbed motion of eq. 82 from (xi0, xi_dot0) at t0 (eqs. 83-84, Fig. 16).

    The rules are those of the module docstring: eq. 83 for xi > 0, eq. 84 at the other leg's
    contact (``delta1``, ``delta2``), landings on the other edge when xi returns to 0, the flat
    foot until the model's ZMP leaves the foot.  The run is judged over the half step, up to
    ``t_contact``; a later ``t_max`` continues it with the configuration frozen (the frozen
    tail of the module docstring) and ends an undecided run there.  Returns a
    :class:`TippingResult`.
    """
    if not prog.t_start <= t0 < prog.t_contact:
        raise ValueError(f't0 = {t0} must lie in [t_start, t_contact) = '
                         f'[{prog.t_start}, {prog.t_contact})')
    t_end = prog.t_contact if t_max is None else max(float(t_max), prog.t_contact)
    tail = t_end > prog.t_contact
    t, xi, xd = float(t0), float(xi0), float(xi_dot0)
    landings = 0
    side = 1 if xi > 0 or (xi == 0 and xd > 0) else -1
    flat = xi == 0.0 and xd == 0.0
    t_flat = min(prog.t_contact, float(prog.t[-1]))
    for _ in range(10 * max_landings + 10):
        if flat:
            if t >= t_flat:
                return TippingResult(True, 'nominal contact', t, 0.0, 0.0, landings)
            s = _tendency(prog, t)
            if s == 0:
                ev = [lambda tt, y: tipping_acceleration(prog, tt, 0.0, 0.0, 1) - TENDENCY_TOL,
                      lambda tt, y: tipping_acceleration(prog, tt, 0.0, 0.0, -1) + TENDENCY_TOL]
                for f, d in zip(ev, (1, -1)):
                    f.terminal, f.direction = True, d
                sol = solve_ivp(lambda tt, y: [0.0], (t, t_flat), [0.0], events=ev,
                                max_step=max(t_flat - t, 1e-9) / 20)
                hit = [(te[0], s_) for te, s_ in zip(sol.t_events, (1, -1)) if len(te)]
                if not hit:
                    return TippingResult(True, 'nominal contact', t_flat, 0.0, 0.0, landings)
                t, s = min(hit)
                t += 1e-7                    # just past the root, where the tendency holds
            side, xi, xd, flat = s, 0.0, 0.0, False
        if side > 0:
            y, yd = _edge_offset(prog, t, xi, xd, 1)
            if y <= 0.0 and yd < 0.0:
                return TippingResult(False, 'overturned', t, xi, xd, landings)
        if prog.pads is not None and np.min(prog.pad_heights(t, xi, side)) <= 0.0:
            return _contact(prog, t, xi, xd, side, delta1, delta2, landings)
        if t >= t_end:
            return _end_of_step(prog, t, xi, xd, side, delta1, delta2, landings, tail)
        q = side

        def rhs(tt, st):
            return [st[1], tipping_acceleration(prog, tt, st[0], st[1], q)]

        def cross(tt, st):
            return st[0]

        def overturn(tt, st):
            return _edge_offset(prog, tt, st[0], st[1], 1)[0]

        def touch(tt, st):
            return float(np.min(prog.pad_heights(tt, st[0], q)))

        def fell(tt, st):
            return q * st[0] - FALL_ANGLE

        cross.terminal, cross.direction = True, -q
        overturn.terminal, overturn.direction = True, -1
        touch.terminal, touch.direction = True, -1
        fell.terminal, fell.direction = True, 1
        events = [(cross, 'cross'), (fell, 'fell')]
        if q > 0:
            events.append((overturn, 'overturn'))
        if prog.pads is not None:
            events.append((touch, 'touch'))
        sol = solve_ivp(rhs, (t, t_end), [xi, xd], events=[e for e, _ in events], rtol=rtol,
                        atol=atol, max_step=0.02)
        hit = [(te[0], nm, ye[0]) for te, ye, (_, nm) in zip(sol.t_events, sol.y_events, events)
               if len(te)]
        if not hit:
            t, xi, xd = float(sol.t[-1]), float(sol.y[0, -1]), float(sol.y[1, -1])
            return _end_of_step(prog, t, xi, xd, q, delta1, delta2, landings, tail)
        te, nm, ye = min(hit, key=lambda h: h[0])
        t, xi, xd = float(te), float(ye[0]), float(ye[1])
        if nm == 'overturn':
            return TippingResult(False, 'overturned', t, xi, xd, landings)
        if nm == 'fell':
            return TippingResult(False, 'fell', t, xi, xd, landings)
        if nm == 'touch':
            return _contact(prog, t, xi, xd, q, delta1, delta2, landings)
        # the foot lands flat (xi = 0); in the frozen tail, the other foot with it
        xi = 0.0
        if t >= prog.t_contact and prog.pads is not None:
            return _contact(prog, t, 0.0, xd, q, delta1, delta2, landings)
        landings += 1
        xd *= _landing_ratio(prog, t, q)
        side = -q
        if abs(xd) < 1e-9 or landings >= max_landings:
            flat, xd = True, 0.0
    return TippingResult(False, 'undecided', t, xi, xd, landings)


def _end_of_step(prog: TippingProgram, t: float, xi: float, xd: float, side: int,
                 delta1: float, delta2: float, landings: int, tail: bool) -> TippingResult:
    """Judge a run that reached the end of its horizon still tipped."""
    if tail:
        return TippingResult(False, 'undecided', t, xi, xd, landings)
    if side < 0 and prog.pads is not None:       # tipped towards the leg that lands now
        return _contact(prog, t, xi, xd, side, delta1, delta2, landings)
    return TippingResult(True, 'survived', t, xi, xd, landings)


def stability_map(prog: TippingProgram, t0: float, xi0: Sequence[float],
                  xi_dot0: Sequence[float], delta1: float = 0.1, delta2: float = 0.1,
                  outcomes: bool = False, **kw):
    """Return the result of Fig. 17: stable[i, j] for the initial state (xi0[i], xi_dot0[j]).

    Each point is a :func:`simulate_tipping` run from t0.  With ``outcomes=True`` also return
    the outcome codes (indices into :data:`OUTCOMES`) of the same shape.
    """
    xs, vs = np.asarray(xi0, dtype=float), np.asarray(xi_dot0, dtype=float)
    stable = np.zeros((len(xs), len(vs)), dtype=bool)
    codes = np.zeros((len(xs), len(vs)), dtype=int)
    for i, x in enumerate(xs):
        for j, v in enumerate(vs):
            r = simulate_tipping(prog, t0, float(x), float(v), delta1, delta2, **kw)
            stable[i, j] = r.stable
            codes[i, j] = OUTCOMES.index(r.outcome)
    return (stable, codes) if outcomes else stable


def half_step(syn, t0: float) -> tuple[int, int]:
    """Return the sample indices [i0, i1) of the half step (one anchor) that contains t0."""
    n = len(syn.t)
    T = float(syn.period)
    if not 0.0 <= t0 < T:
        raise ValueError(f't = {t0} s lies outside the period [0, {T:g}) s')
    i = int(np.searchsorted(syn.t, t0, side='right')) - 1
    anchor = np.asarray(syn.anchor)
    i0 = i
    while i0 > 0 and anchor[i0 - 1] == anchor[i]:
        i0 -= 1
    i1 = i + 1
    while i1 < n and anchor[i1] == anchor[i]:
        i1 += 1
    return i0, i1


def single_support_times(syn, t0: float) -> tuple[float, float]:
    """Return the single-support interval [t_a, t_b) of the half step containing t0."""
    i0, i1 = half_step(syn, t0)
    sw = np.flatnonzero(np.asarray(syn.contact)[i0:i1, 1] == _swing_code())
    if len(sw) == 0:
        raise ValueError('the half step has no single support')
    t_end = float(syn.t[i1]) if i1 < len(syn.t) else float(syn.period)
    return float(syn.t[i0 + sw[0]]), (float(syn.t[i0 + sw[-1] + 1]) if i0 + sw[-1] + 1 < i1
                                      else t_end)


def tipping_program(syn, bm, plane: str = 'frontal', t0: float = 0.0,
                    inertia: str = 'composite', edges: str = 'pads') -> TippingProgram:
    """Return the Fig. 15 model of the half step of ``syn`` that contains t0 (eqs. 75-77).

    The table runs from the half step's first sample (t_start, the anchor's heel strike) to its
    end (t_contact, the other foot's nominal heel strike; one extra point just before it, with
    the left limits of the program).  ``inertia='composite'``: J_r = the composite inertia at
    t_start, internal moment = dL_G/dt . n; ``'eq77'``: J_r of eq. 77 at t_start and the
    internal moment J_r alpha_r'' (module docstring).  Raises ValueError if t0 is not in single
    support or eq. 77 gives no usable J_r.
    """
    if inertia not in INERTIA_MODES:
        raise ValueError(f'inertia must be one of {INERTIA_MODES}, got {inertia!r}')
    if plane not in PLANES:
        raise ValueError(f'plane must be one of {PLANES}, got {plane!r}')
    i0, i1 = half_step(syn, t0)
    ta, tb = single_support_times(syn, t0)
    if not ta <= t0 < tb:
        raise ValueError(f't = {t0:g} s is not in single support (the half step has it in '
                         f'[{ta:g}, {tb:g}) s)')
    kin = synergy_kinematics(syn, bm, plane, np.arange(i0, i1))
    t_c = float(syn.t[i1]) if i1 < len(syn.t) else float(syn.period)
    sp = _Sampler(bm)
    te = math.nextafter(t_c, -math.inf) - 1e-9
    last = sp.sample(syn.evaluate(te, 0), syn.evaluate(te, 1), syn.evaluate(te, 2),
                     'lr'[int(syn.anchor[i1 - 1])], syn.anchor_pos[i1 - 1],
                     _pivot_of(syn.contact[i1 - 1, 0]), plane)
    t = np.append(kin.t, te)
    com = np.vstack([kin.com, last[0]])
    dcom = np.vstack([kin.dcom, last[1]])
    ddcom = np.vstack([kin.ddcom, last[2]])
    moment = np.append(kin.moment, last[4])
    pads = np.concatenate([kin.pads, last[5][None]], axis=0)
    l1 = foot_edges(bm.params, plane, edges)
    if inertia == 'composite':
        j_r = float(kin.inertia[0])
        mom = moment
    else:
        dda = stick_kinematics(com, dcom, ddcom)[5]
        j_r = float(eq77_inertia(kin.mass, com[0], ddcom[0], dda[0], kin.gravity))
        if not (abs(dda[0]) > 1e-6 and math.isfinite(j_r) and j_r > 0):
            raise ValueError(f'eq. 77 gives J_r = {j_r:.4g} kg m^2 at the start of the half step '
                             f'(alpha_r\'\' = {dda[0]:.4g} rad/s^2): no usable inertia; use '
                             f"inertia='composite'")
        mom = j_r * dda
    return TippingProgram(t, com, dcom, ddcom, kin.mass, j_r, l1, kin.gravity, mom, pads,
                          kin.pad_radius, t_start=float(syn.t[i0]), t_contact=te)


# ---------------------------------------------------------------------------- command line
class _Parser(argparse.ArgumentParser):
    def error(self, message):
        self.exit(2, f'{self.prog}: error: {message}\n')


def _positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected an integer, got {text!r}') from None
    if v < 2:
        raise argparse.ArgumentTypeError(f'must be at least 2, got {v}')
    return v


def _fraction(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected a number, got {text!r}') from None
    if not 0.0 <= v <= 1.0:
        raise argparse.ArgumentTypeError(f'must lie in [0, 1], got {v}')
    return v


def build_parser() -> argparse.ArgumentParser:
    """Return the command-line parser."""
    p = _Parser(prog='python -m biped_control.synthesis.stability',
                description='Stability margin of a synergy (Vukobratovic & Stepanenko 1972, '
                            'eqs. 68-84): plots of Fig. 14, Fig. 17 and the margin along the '
                            'synergy.')
    p.add_argument('--synergy', required=True, type=Path, help='synergy file (synergy.npz)')
    p.add_argument('--out', required=True, type=Path, help='output folder')
    p.add_argument('--plane', default='frontal', choices=PLANES + ('both',),
                   help='plane of the tipping (default frontal, the paper\'s)')
    p.add_argument('--time', type=float, default=None,
                   help='instant of the synergy in s (default: the middle of the first single '
                        'support)')
    p.add_argument('--biped', default=None, help='biped parameter file (default '
                                                 'config/biped.yaml)')
    p.add_argument('--edges', default='pads', choices=EDGE_SOURCES,
                   help='foot edges: the transducer pads (default) or the foot outline')
    p.add_argument('--field', default='inertial', choices=FIELDS,
                   help="Fig. 12-14 model: frozen with the gait's inertial forces (default) or "
                        "under gravity alone (the paper's very slow gait)")
    p.add_argument('--inertia', default='composite', choices=INERTIA_MODES,
                   help='J_r of eq. 82: composite inertia (default) or eq. 77')
    p.add_argument('--grid', type=_positive_int, default=21,
                   help='points per axis of the Fig. 17 map (default 21)')
    p.add_argument('--delta1', type=_fraction, default=0.1, help='delta_1 of eq. 84 (0.1)')
    p.add_argument('--delta2', type=_fraction, default=0.1, help='delta_2 of eq. 84 (0.1)')
    p.add_argument('--tail', type=float, default=0.0,
                   help='s: continue the Fig. 17 runs past the end of the step with the '
                        'configuration frozen (default 0: judge within the step, as the paper)')
    p.add_argument('--safety', type=_fraction, default=0.5,
                   help='margin coefficient of the dashed line of Fig. 14 (default 0.5)')
    return p


def main(argv=None) -> int:
    """Run the command line; return the exit status (0 ok, 2 bad arguments or files)."""
    p = build_parser()
    args = p.parse_args(argv)
    from ..params import ConfigError, load_params
    from ..plant.model import BipedModel
    from ..synergy_file import Synergy
    if not args.synergy.is_file():
        p.exit(2, f'{p.prog}: error: {args.synergy}: no such file\n')
    try:
        syn = Synergy.load(args.synergy)
    except ValueError as exc:
        p.exit(2, f'{p.prog}: error: {exc}\n')
    try:
        bm = BipedModel(load_params(args.biped))
    except ConfigError as exc:
        p.exit(2, f'{p.prog}: error: {exc}\n')
    if not (math.isfinite(args.tail) and args.tail >= 0):
        p.exit(2, f'{p.prog}: error: --tail must be >= 0 s, got {args.tail}\n')
    try:
        if args.time is None:
            ta, tb = single_support_times(syn, 0.0)
            t0 = 0.5 * (ta + tb)
        else:
            t0 = float(args.time)
            ta, tb = single_support_times(syn, t0)
            if not ta <= t0 < tb:
                raise ValueError(f'--time {t0:g} s is not in single support; choose a time in '
                                 f'[{ta:g}, {tb:g}) s')
    except ValueError as exc:
        p.exit(2, f'{p.prog}: error: {exc}\n')
    try:
        args.out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        p.exit(2, f'{p.prog}: error: {args.out}: cannot create folder: {exc.strerror}\n')
    from ..run import plots
    planes = PLANES if args.plane == 'both' else (args.plane,)
    summary = {'synergy': str(args.synergy), 't0': t0, 'planes': {}}
    for plane in planes:
        try:
            prog = tipping_program(syn, bm, plane, t0, args.inertia, args.edges)
        except ValueError as exc:
            p.exit(2, f'{p.prog}: error: {exc}\n')
        mas = margin_along_synergy(syn, bm, plane, args.edges, args.field)
        k = int(np.argmin(np.abs(mas.t - t0)))
        mdl = mas.model(k)
        xs = 1.5 * float(np.max(np.abs(mas.critical_angle[k]))) or 0.05
        vs = 1.5 * float(np.max(mas.critical_rate[k])) or 0.3
        xi0 = np.linspace(-xs, xs, args.grid)
        xd0 = np.linspace(-vs, vs, args.grid)
        kw = {'t_max': prog.t_contact + args.tail} if args.tail > 0 else {}
        stable, codes = stability_map(prog, t0, xi0, xd0, args.delta1, args.delta2,
                                      outcomes=True, **kw)
        title = (f"{syn.meta.get('gait', 'synergy')}, S = {syn.meta.get('S', float('nan')):.2f}"
                 f", T = {syn.period:.3f} s, t = {t0:.3f} s, {plane} plane, "
                 f"{args.field} field" + ('' if mdl.stands() else
                                          ' (the frozen model does not stand here)'))
        files = {name: args.out / f'{name}_{plane}.png' for name in ('fig14', 'fig17', 'margin')}
        plots.stability_region(mdl, files['fig14'], title, safety=args.safety)
        plots.stability_map(xi0, xd0, stable, codes, files['fig17'], title, model=mdl)
        plots.margin_along_synergy(mas, files['margin'], title)
        summary['planes'][plane] = {
            'files': {k_: str(v) for k_, v in files.items()},
            'field': args.field, 'stands': mdl.stands(),
            'l2': mdl.l2, 'alpha': mdl.alpha, 'J': mdl.inertia, 'J_r': prog.inertia,
            'l1': list(mdl.l1), 'critical_angle': [mdl.critical_angle(1), mdl.critical_angle(-1)],
            'barrier_J': [mdl.barrier(1), mdl.barrier(-1)],
            'critical_rate': [float(v) for v in mas.critical_rate[k]],
            'map_stable_fraction': float(np.mean(stable)),
            'map_outcomes': {o: int(np.sum(codes == i)) for i, o in enumerate(OUTCOMES)},
            'nominal': simulate_tipping(prog, t0, 0.0, 0.0, args.delta1, args.delta2).outcome}
        print(f"{plane}: xi* = {math.degrees(mdl.critical_angle(1)):+.2f} / "
              f"{math.degrees(mdl.critical_angle(-1)):+.2f} deg, critical rate at 0 = "
              f"{summary['planes'][plane]['critical_rate'][0]:.3f} / "
              f"{summary['planes'][plane]['critical_rate'][1]:.3f} rad/s, "
              f"{100 * np.mean(stable):.0f} % of the map stable -> {args.out}")
    (args.out / 'stability.json').write_text(json.dumps(summary, indent=2))
    return 0


if __name__ == '__main__':
    sys.exit(main())
