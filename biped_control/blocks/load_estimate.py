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

"""The load estimate: the transducers' force against the force the synergy plans (no rclpy).

Not in the paper, which computes the servo loads F_Lj(t) of the signal generator from the model
alone (Fig. 18, "the kinematic dynamic algorithm").  A plant whose masses differ from the
model's by a uniform factor s needs s F_Lj(t) along the same motion (every inverse-dynamics
load scales with a uniform mass error), and its vertical ground reaction is s times the planned
one, ``F_z(t)`` of the inverse dynamics at the synergy's sample (the sum of the six transducer
forces of Fig. 9 on level ground).  So the ratio of the measured total to the planned
``F_z(t)`` at the same phase, low-passed with time constant ``time_constant``, estimates s
without the step-frequency ripple a ratio to the weight has (the planned force ranges from
0.65 to 2.85 weights over a step of the level gait).  K_j then carries ``s F_L``
(:meth:`biped_control.blocks.program.LoadFeedforward.equivalent_input`'s ``scale``).
"""

from __future__ import annotations

import math

import numpy as np

from ..plant.model import BipedModel
from ..synergy_file import CONTACT_NAMES, Synergy
from ..synthesis.zmp import ZmpDynamics

#: The planned force below which a sample gives no estimate [share of the weight].
MIN_SHARE = 0.2


def planned_vertical_force(syn: Synergy, bm: BipedModel) -> np.ndarray:
    """Return the vertical ground reaction [N] the synergy plans at each of its samples.

    ``ZmpDynamics.place`` of the sample (phi, phi', phi'', its anchor foot at its position, the
    pivot of its contact code), then ``ground_wrench()[0][2]``: the inverse dynamics of the
    whole biped along the synergy, as the synthesis computed it.
    """
    zd = ZmpDynamics(bm)
    out = np.empty(len(syn.t))
    for i, t in enumerate(syn.t):
        phi, dphi, ddphi = (np.asarray(syn.evaluate(float(t), nu=nu), dtype=float)
                            for nu in (0, 1, 2))
        zd.place(phi, dphi, ddphi, 'lr'[int(syn.anchor[i])], syn.anchor_pos[i],
                 CONTACT_NAMES.get(int(syn.contact[i, 0]), 'flat'))
        out[i] = zd.ground_wrench()[0][2]
    return out


def planned_at(syn: Synergy, planned: np.ndarray, t_gait: float) -> float:
    """Return ``planned`` (n,) of ``syn``'s samples at phase ``t_gait`` (periodic, held)."""
    u = float(t_gait) % syn.period
    i = max(int(np.searchsorted(syn.t, u, side='right')) - 1, 0)
    return float(planned[i])


class LoadEstimator:
    """The low-passed ratio of the measured to the planned vertical ground force.

    ``update(t_gait, total, dt)``: ``t_gait`` the synergy's phase [s] (periodic), ``total`` the
    sum of the six pad forces [N], ``dt`` the time since the last update [s].  The first
    order low-pass is integrated exactly (``exp(-dt / time_constant)``); samples whose planned
    force is below MIN_SHARE of the weight are skipped.  ``scale`` starts at 1.
    """

    def __init__(self, syn: Synergy, bm: BipedModel, time_constant: float,
                 planned: np.ndarray | None = None):
        """Precompute the planned force (or take ``planned``, (n,) N, per sample)."""
        if not time_constant > 0:
            raise ValueError(f'time_constant must be positive, got {time_constant}')
        self.syn, self.tc = syn, float(time_constant)
        self.planned = planned_vertical_force(syn, bm) if planned is None else planned
        self.floor = MIN_SHARE * bm.total_mass * -float(bm.model.opt.gravity[2])
        self.scale = 1.0

    def planned_at(self, t_gait: float) -> float:
        """Return the planned vertical force [N] at phase ``t_gait`` (sample and hold)."""
        return planned_at(self.syn, self.planned, t_gait)

    def update(self, t_gait: float, total: float, dt: float) -> float:
        """Fold in one reading at phase ``t_gait``; return the estimate."""
        return self.fold(self.planned_at(t_gait), total, dt)

    def fold(self, planned: float, total: float, dt: float) -> float:
        """Fold in one reading against the planned force ``planned`` [N]; return the estimate."""
        if planned >= self.floor and math.isfinite(total) and dt > 0:
            a = 1.0 - math.exp(-dt / self.tc)
            self.scale += a * (total / planned - self.scale)
        return self.scale
