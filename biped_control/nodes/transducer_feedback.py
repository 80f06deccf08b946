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

"""transducer_feedback: the pressure-transducer block of Fig. 18 (eqs. 35-39).

Each ``joint_states`` message is one control tick.  At its gait time ``t - t0`` (clamped at 0,
as the function generators hold the first pose before the gait starts) the synergy names the
anchor foot and the nominal point p of the ZMP law (relative to the anchor's sole point N).
From the tick's ``foot_forces`` (the three pads F_Az, F_Bz, F_Cz of each foot) the core
:class:`biped_control.blocks.transducer.TransducerBlock` computes eq. 35's moments about p and
their increments against the nominal regime, eqs. 37-39's ``dpsi'', dtheta''`` (Delta_1
corrected) and whether all three pads of the anchor carry at least ``threshold`` N (the method
holds only then; an unloaded pad is reported in the diagnostics, e.g. "B unloaded"); the
reference loop's :class:`biped_control.blocks.compensation.TransducerCompensation` computes
its ticks with the same block.

Topics: subscribes ``foot_forces`` (sensor_msgs/JointState as a stamped, named vector:
name = [l_A, l_B, l_C, r_A, r_B, r_C], effort = the forces in N; with ``sync`` those of the
tick, else the newest) and
``joint_states`` (sensor_msgs/JointState, the tick); publishes ``transducer_feedback``
(sensor_msgs/JointState used as a stamped, named vector: name = FEEDBACK_FIELDS [M_x, M_y,
dM_x, dM_y, ddpsi, ddtheta, all_loaded], effort = their values in N m, rad/s^2 and 1.0/0.0,
header.stamp = the tick's, so that the compensator can take the feedback of its own tick).
"""

from __future__ import annotations

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import Vector3Stamped
from sensor_msgs.msg import JointState

from ..blocks.program import FunctionGenerators
from ..blocks.transducer import LOAD_THRESHOLD, TransducerBlock
from ..plant.model import BipedModel
from .common import (BipedNode, check_foot_forces, check_joint_states, count_sequence,
                     load_synergy, ParameterSpec, QOS_CONTROL, run_node, stamp_ns,
                     stamp_msg, stamp_seconds, TickJoin, TickSequence)
from .programs import dominant, FEEDBACK_FIELDS, feedback_message, make_schedule, switch_to

PARAMS = (
    ParameterSpec('synergy_file', '', 'synergy.npz (ZMP law, anchor, eq. 39 coefficients)',
                  read_only=True),
    ParameterSpec('threshold', LOAD_THRESHOLD, 'N; a transducer above it is loaded',
                  lo=0.0, hi=1e4),
    ParameterSpec('t0', 0.0, 'clock time (s) of the first left heel strike: the gait start',
                  lo=0.0, hi=1e9, read_only=True),
    ParameterSpec('synergy_library', '', 'comma-separated synergy files of other (S, T) that '
                  'gait_command may select (an index.json: its files)', read_only=True),
    ParameterSpec('sync', False, 'compute a tick only with the foot_forces stamped with it '
                  '(lock-step); false: with the newest', read_only=True),
)


class TransducerFeedback(BipedNode):
    """Turn the anchor foot's pad forces into moment and acceleration increments (35-39).

    A ``gait_command`` (geometry_msgs/Vector3Stamped: S, T) switches the nominal regime to
    another synergy of ``synergy_library`` at the step boundary where the function generators
    switch (biped_control.blocks.schedule.GaitSchedule), by the larger share of the blend
    (programs.dominant).
    """

    def __init__(self, **kwargs):
        """Declare the parameters, precompute eq. 39 along the synergy, subscribe, publish."""
        super().__init__('transducer_feedback', PARAMS, **kwargs)
        if not self.p['synergy_file']:
            raise ValueError('parameter synergy_file is required')
        self.synergy = load_synergy(self.p['synergy_file'])
        self.bm = BipedModel()
        self.schedule, self.library = make_schedule(self)
        for syn in [self.synergy] + self.library:      # eq. 39 comes from the model
            syn.check_biped(self.bm.params, "the transducer block's model")
        self.switch_time = None
        self.regimes = {id(self.synergy): self._regime(self.synergy)}
        self.forces = None
        self.join = TickJoin(self, ('forces',), 'conflicting_forces')     # sync
        self.ticks = 0
        self.sequence = TickSequence()
        self.newest_ns = None      # the newest tick (gait commands stamped before it: late)
        self.unloaded: tuple = ()
        self.last = None
        self.counters.update(forces_missing=0, singular=0, late_states=0, early_states=0,
                             resyncs=0, conflicting_forces=0, dropped_future=0,
                             nonfinite_output=0)
        self.pub = self.create_publisher(JointState, 'transducer_feedback', QOS_CONTROL)
        self.create_subscription(JointState, 'foot_forces', self.on_forces, QOS_CONTROL)
        self.create_subscription(JointState, 'joint_states', self.on_state, QOS_CONTROL)
        self.create_subscription(Vector3Stamped, 'gait_command', lambda m: switch_to(self, m),
                                 QOS_CONTROL)
        self.create_timer(1.0, self._diagnostics)

    def _regime(self, syn) -> tuple:
        """Return (FunctionGenerators, TransducerBlock) of one synergy."""
        return FunctionGenerators(syn, 0.0), TransducerBlock(syn, self.bm)

    def regime(self, t: float) -> tuple:
        """Return (FunctionGenerators, TransducerBlock, gait time) at clock time ``t``."""
        syn, tg = dominant(self.schedule, t)
        if id(syn) not in self.regimes:
            self.regimes[id(syn)] = self._regime(syn)
        return (*self.regimes[id(syn)], tg)

    def on_forces(self, msg: JointState) -> None:
        """Keep the newest six pad forces (TRANSDUCER_ORDER, in effort); synced, by tick."""
        f = check_foot_forces(msg)
        if isinstance(f, str):
            return self.reject(f)
        ns = stamp_ns(msg.header.stamp)
        if not self.p['sync']:
            self.forces = f
            return
        if not self.join.file('forces', ns, f, self.newest_ns):
            return                                  # a tick already computed, or a repeat
        self.forces = f
        self._drain()

    def compute(self, t: float, forces: np.ndarray) -> tuple[str, list]:
        """Return (anchor, the seven FEEDBACK_FIELDS values) at clock time ``t``."""
        fg, block, tg = self.regime(t)
        anchor = fg.anchor(tg)
        values, self.unloaded = block.feedback(fg.sample(tg), anchor, forces,
                                               self.p['threshold'])
        return anchor, values

    def on_state(self, msg: JointState) -> None:
        """One control tick: publish the transducer feedback for the newest forces."""
        checked = check_joint_states(msg)
        if isinstance(checked, str):
            return self.reject(checked)
        ns = stamp_ns(msg.header.stamp)
        if count_sequence(self, self.sequence, ns) in ('late', 'early'):
            return
        self._answer(ns, stamp_seconds(msg.header.stamp))

    def _answer(self, ns: int, t: float) -> None:
        """Compute and publish tick ``ns`` (clock time ``t``); synced, once its forces are in.

        Synced, the tick is parked and computed, in the order of the ticks, when its forces
        have arrived (``TickJoin``: with the plant's ``pipeline`` two ticks are in flight).
        """
        if self.p['sync']:
            self.join.wait(ns, t)
            self._drain()
            return
        self._compute_tick(ns, t, self.forces)

    def _drain(self) -> None:
        """Compute the parked ticks whose forces are in, oldest first."""
        for ns, t in self.join.ready(('forces',)):
            forces, = self.join.take(ns, ('forces',), keep=True)   # for a repeated tick
            self._compute_tick(ns, t, forces)

    def _compute_tick(self, ns: int, t: float, forces) -> None:
        """Compute and publish the feedback of tick ``ns`` (clock time ``t``)."""
        if forces is None:
            self.counters['forces_missing'] += 1
            return
        try:
            self.anchor, values = self.compute(t, forces)
        except np.linalg.LinAlgError:
            self.counters['singular'] += 1
            return
        if not np.all(np.isfinite(values)):        # never publish NaN or inf: "unloaded"
            self.counters['nonfinite_output'] += 1
            values = [0.0] * len(FEEDBACK_FIELDS)
        self.ticks += 1
        self.last = values
        self.pub.publish(feedback_message(values, stamp_msg(ns)))

    def _diagnostics(self) -> None:
        values = {'ticks': self.ticks, 'switch_time': self.switch_time}
        if self.last is not None:
            values.update({k: f'{v:.6g}' for k, v in zip(FEEDBACK_FIELDS, self.last)},
                          anchor=self.anchor)
        if self.unloaded:
            self.publish_diagnostics(DiagnosticStatus.WARN,
                                     f"{', '.join(self.unloaded)} unloaded", values)
        else:
            self.publish_diagnostics(values=values)


def main(args=None) -> int:
    """Run the transducer_feedback node."""
    return run_node(TransducerFeedback, args, __doc__, PARAMS)


if __name__ == '__main__':
    raise SystemExit(main())
