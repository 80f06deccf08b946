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

"""The stability margin of the measured state along a synergy (eqs. 68-74, Fig. 14).

M. Vukobratovic and J. Stepanenko, "On the Stability of Anthropomorphic Systems", Mathematical
Biosciences 15 (1972), section "Stability margin of anthropomorphic system".  What the
stability_monitor node computes each tick, without ROS (:class:`MarginMonitor`):

* the frozen model of Fig. 12 at every sample of the synergy, in both planes
  (:func:`biped_control.synthesis.stability.margin_along_synergy`), by default with the
  inertial field, the gait as it is walked: under gravity alone the level gait's frontal
  region is empty, since its CoM lies beyond the inner pads while the ZMP is held on the foot
  by the CoM's acceleration;
* the measured tipping of the anchor foot (xi_s, xi_f) and its rates from the IMU and the
  joint angles, as eq. 25 relates them (:func:`foot_tipping`), minus the same reading of the
  ideal synergy (:func:`nominal_tipping`: in the heel and toe phases the anchor rolls by
  program), turned into the xi of each plane (frontal:
  -xi_f on a left anchor, +xi_f on a right one; sagittal: -xi_s; the
  biped_control.synthesis.stability module docstring);
* the margin mu = 1 - (E - E_p(0)) / (E_p* - E_p(0)) of that state (eqs. 72-74,
  :meth:`biped_control.synthesis.stability.EquivalentModel.margin`, ``rule='paper'``): 1 at
  rest on the program, 0 on the boundary of the closed region of Figs. 13-14, negative
  outside.  The dashed line of the text's Fig. 14 (Fig. 13 by caption) is a margin
  coefficient: the state should keep mu >= it (:data:`COEFFICIENT`).

Where the one-foot model does not apply the margin of that plane is 1 (``applies`` False): in
double support (both feet on the ground by program), and where the frozen model's ZMP lies
closer than ``clearance`` to an edge or beyond it (:func:`zmp_clearance`; default the pad
radius, 8 mm: within it the edge is a rolling sphere, not the sharp edge of Fig. 12, and the
barrier tends to zero, so that mu of any state goes to minus infinity).  In the level gait
that is the sagittal plane at the start and the end of the flat-foot phase and while the
anchor rolls on its toes (the ZMP law of Fig. 5 runs from the heel edge to the toe edge).

The pad forces tell the same from below: a pad of the anchor that carries less than the
threshold means the foot stands on an edge (:attr:`MarginReading.unloaded`); the margin is
taken from the IMU.

The tipping (:func:`biped_control.blocks.compensation.foot_tipping`, which the compensating
block reads too) is the IMU's tilt without its heading: the trunk orientation
R = R_z(yaw) R_x(roll) R_y(pitch), roll = asin R_zy, pitch = atan2(-R_zx, R_zz), and the rates
from the gyro in the heading frame.  What the monitor measures on the level walk is in
docs/benchmarks.md ("The stability margin").
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass
import math

import numpy as np

from ..plant.model import BipedModel, SIDES
from ..synergy_file import Synergy
from ..synthesis.stability import (EDGE_SOURCES, EquivalentModel, FIELDS, margin_along_synergy,
                                   PLANES, RULES)
from .compensation import foot_tipping, nominal_tipping  # noqa: F401 (re-exported)
from .program import FunctionGenerators
from .transducer import LOAD_THRESHOLD, unloaded_transducers

#: The dashed line of the text's Fig. 14: the margin coefficient a state should keep (mu >= it).
COEFFICIENT = 0.5
#: Row of EXTERNAL_ANGLES with the trunk's absolute pitch (eq. 25: B[4] phi* = psi_abs).
_TRUNK_ROW = 4


def zmp_clearance(model: EquivalentModel) -> tuple[float, float]:
    """Return the distances (m) of the frozen model's ZMP inside its edges (xi > 0, xi < 0).

    The ZMP of the frozen field is where the moment of eq. 82 at xi = 0 vanishes; the edge of
    side s has dE_p/dxi(0) = m (g + a_h) s (u_zmp - u_s), u_s the edge's u.  Negative: the ZMP
    lies beyond that edge (the model does not stand).
    """
    g = model.gravity + model.accel[1]
    out = []
    for s in (1, -1):
        r = model.lever(s)
        out.append(s * (g * r[0] - model.accel[0] * r[1] + model.moment / model.mass) / g)
    return out[0], out[1]


class _Frozen:
    """One frozen model's numbers for the margin of eqs. 72-74 in plain floats (per tick)."""

    def __init__(self, mdl: EquivalentModel):
        self.model = mdl
        self.m, self.l2, self.alpha = mdl.mass, mdl.l2, mdl.alpha
        self.l1 = mdl.l1
        self.a_u, self.g = mdl.accel[0], mdl.gravity + mdl.accel[1]
        self.moment = mdl.moment
        self.v0 = self.potential(0.0)
        self.side = {s: (mdl.barrier(s), abs(mdl.critical_angle(s)), mdl.pivot_inertia(s))
                     for s in (1, -1)}

    def potential(self, xi: float) -> float:
        """Return E_p(xi) of eq. 68 in the frozen field (EquivalentModel.potential_energy)."""
        q, l1 = (1.0, self.l1[0]) if xi >= 0.0 else (-1.0, self.l1[1])
        u = -q * l1 + q * l1 * math.cos(xi) + self.l2 * math.cos(self.alpha + xi)
        h = self.l2 * math.sin(self.alpha + xi) + q * l1 * math.sin(xi)
        return self.m * (self.a_u * u + self.g * h) + self.moment * xi

    def margin(self, xi: float, xi_dot: float) -> float:
        """Return mu of eqs. 72-74 as printed (EquivalentModel.margin, rule 'paper')."""
        s = 1 if xi > 0 or (xi == 0 and not xi_dot < 0) else -1
        b, xs, j0 = self.side[s]
        ep = self.potential(xi) - self.v0
        ek = 0.5 * j0 * xi_dot * xi_dot
        if abs(xi) <= xs:
            return 1.0 - (ep + ek) / b
        return 1.0 - (2.0 * b - ep + ek) / b


@dataclass(frozen=True)
class MarginReading:
    """One tick of :meth:`MarginMonitor.reading`; per plane in PLANES order (frontal, sagittal).

    ``margin`` (2,): mu of eqs. 72-74 (1 where the model does not apply); ``xi``, ``xi_dot``
    (2,): the anchor foot's tipping in each plane off the program (rad, rad/s); ``applies``
    (2,): the one-foot model applies; ``anchor``: 'l' or 'r'; ``sample``: the synergy sample;
    ``unloaded``: the anchor's pads below the threshold ('A', 'B', 'C'; () without forces).
    """

    margin: np.ndarray
    xi: np.ndarray
    xi_dot: np.ndarray
    applies: np.ndarray
    anchor: str
    sample: int
    unloaded: tuple = ()

    @property
    def smallest(self) -> float:
        """Return the smaller of the two planes' margins."""
        return float(min(self.margin))

    def finite(self) -> bool:
        """Return True unless a margin or a tipping value is NaN or inf (then not published)."""
        return all(math.isfinite(v) for v in (*self.margin, *self.xi, *self.xi_dot))


class MarginMonitor:
    """The margin of the measured state along one synergy (module docstring; eqs. 68-74).

    ``edges``: the foot edges (:func:`biped_control.synthesis.stability.foot_edges`: 'pads',
    the only contacts of the model's foot, or 'outline'); ``field``: 'inertial' (default) or
    'gravity' (the paper's very slow gait); ``rule``: 'paper' (eqs. 72-74 as printed) or
    'impacts' (:meth:`EquivalentModel.margin`); ``clearance`` (m): the least distance of the
    frozen ZMP from the edges at which the model applies (default the pad radius).
    Construction places every sample of the synergy three times.
    """

    def __init__(self, syn: Synergy, bm: BipedModel, edges: str = 'pads',
                 field: str = 'inertial', rule: str = 'paper', clearance: float | None = None):
        """Precompute the frozen models of both planes and the nominal tipping per sample."""
        if edges not in EDGE_SOURCES or field not in FIELDS or rule not in RULES:
            raise ValueError(f'edges, field and rule must be in {EDGE_SOURCES}, {FIELDS}, '
                             f'{RULES}; got {edges!r}, {field!r}, {rule!r}')
        self.syn, self.rule = syn, rule
        self.clearance_min = float(bm.params.transducers.radius) if clearance is None \
            else float(clearance)
        self.fg = FunctionGenerators(syn, 0.0)
        self.rows = {sd: np.asarray(syn.B[k], dtype=float)[_TRUNK_ROW, :8]
                     for k, sd in enumerate(SIDES)}
        self.along = {pl: margin_along_synergy(syn, bm, pl, edges, field) for pl in PLANES}
        n = len(syn.t)
        self.clearance = np.zeros((n, 2))
        self.applies = np.zeros((n, 2), dtype=bool)
        self.frozen = {pl: [None] * n for pl in PLANES}
        for j, pl in enumerate(PLANES):
            a = self.along[pl]
            for k in range(n):
                mdl = a.model(k)
                self.clearance[k, j] = min(zmp_clearance(mdl))
                if a.single[k] and a.stands[k] and self.clearance[k, j] >= self.clearance_min:
                    self.applies[k, j] = True
                    self.frozen[pl][k] = _Frozen(mdl)
        self.nominal_xi, self.nominal_rate = nominal_tipping(syn, bm)
        nominal = np.hstack([self.nominal_xi, self.nominal_rate])
        # closed over the period, as plain floats for the interpolation of each tick
        self._t = np.append(np.asarray(syn.t, dtype=float), syn.period).tolist()
        self._nominal = np.vstack([nominal, nominal[:1]]).tolist()

    def model(self, plane: str, k: int) -> EquivalentModel | None:
        """Return the Fig. 12 model of sample ``k`` in ``plane``, None where it does not apply."""
        f = self.frozen[plane][k]
        return None if f is None else f.model

    def plane_tipping(self, t: float, anchor: str, q, dq, gyro,
                      quat) -> tuple[np.ndarray, np.ndarray]:
        """Return (xi, xi') (2,) in the planes (frontal, sagittal), off the ideal synergy.

        ``t`` is the gait time; the nominal tipping is interpolated linearly in it.
        """
        xi, rate = foot_tipping(self.rows[anchor], np.asarray(q, dtype=float),
                                np.asarray(dq, dtype=float), gyro, quat)
        ph, tt = self.fg.phase(t), self._t
        k = min(max(bisect.bisect_right(tt, ph) - 1, 0), len(tt) - 2)
        w = (ph - tt[k]) / (tt[k + 1] - tt[k])
        nom = [(1.0 - w) * a + w * b for a, b in zip(self._nominal[k], self._nominal[k + 1])]
        f = -1.0 if anchor == 'l' else 1.0                     # frontal u: towards the other
        return (np.array([f * (xi[1] - nom[1]), -(xi[0] - nom[0])]),
                np.array([f * (rate[1] - nom[3]), -(rate[0] - nom[2])]))

    def reading(self, t: float, q, dq, gyro, quat, forces=None,
                threshold: float = LOAD_THRESHOLD) -> MarginReading:
        """Return the margin of the measured state at gait time ``t`` (:class:`MarginReading`).

        ``q``, ``dq`` (8,): the joints (COORDS); ``gyro`` (3,), ``quat`` (w, x, y, z): the IMU
        (site frame, as the plant's); ``forces`` (6,): the pads (TRANSDUCER_ORDER) or None.
        """
        i = self.fg.sample(t)
        anchor = self.fg.anchor(t)
        xi, xd = self.plane_tipping(t, anchor, q, dq, gyro, quat)
        mu = np.ones(2)
        for j, pl in enumerate(PLANES):
            f = self.frozen[pl][i]
            if f is not None:
                mu[j] = f.margin(float(xi[j]), float(xd[j])) if self.rule == 'paper' \
                    else float(f.model.margin(xi[j], xd[j], self.rule))
        unloaded = ()
        if forces is not None:
            k = SIDES.index(anchor)
            unloaded = unloaded_transducers(np.asarray(forces, dtype=float)[3 * k:3 * k + 3],
                                            threshold)
        return MarginReading(mu, xi, xd, self.applies[i].copy(), anchor, i, unloaded)
