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

"""stability_monitor: the stability margin of the measured state (eqs. 68-74, Fig. 14).

Each ``joint_states`` message is one control tick.  At its gait time ``t - t0`` (clamped at
0) the synergy names the anchor foot and the sample whose frozen model of Fig. 12 applies
(:class:`biped_control.blocks.margin.MarginMonitor`).  From the tick's ``imu`` (trunk
orientation and gyro) and joint angles the node reads the anchor foot's tipping xi and xi'
off the program in the frontal and the sagittal plane (eq. 25), and publishes its margin

    mu = 1 - (E_k + E_p - E_p(0)) / (E_p* - E_p(0))       (eqs. 72-74, E_p* of the side of xi)

per plane: 1 at rest on the program, 0 on the boundary of the closed region of Figs. 13-14
(E_k + E_p = E_p*, eq. 72), negative outside (beyond the critical angle, mirrored about the
hump).  The frozen model keeps the synergy's inertial forces (``field = inertial``; under
gravity alone the level gait's frontal region is empty).  Where the one-foot model does not
apply the plane's margin is 1: in double support, and where the program puts the ZMP within
``clearance`` of an edge (the sagittal plane at the ends of the flat-foot phase and while the
foot rolls on its toes).  The ``foot_forces`` of the anchor name its unloaded pads (a foot
on an edge is tipping): in the diagnostics.

Diagnostics (every second): WARN when, since the last report, the margin stayed below
``coefficient`` (the dashed line of the text's Fig. 14, Fig. 13 by caption: "the
compensation system should be engaged earlier") for at least ``persistence`` seconds of
consecutive ticks, ERROR when it stayed below 0 (outside the region) that long; with the
margins, xi, xi' and the anchor of the newest tick, the smallest margin of the period and its
plane, the counts of ticks below the coefficient and outside, and of the episodes that lasted.
The persistence keeps the level for what lasts: over 30 s the nominal level gait dips below 0
for at most 24 ms and below the default coefficient 0.5 for at most 44 ms after each landing
(the foot still rocks on a small barrier), while a 30 N forward push that ends in a fall stays
below 0.5 for 312 ms from 2.56 s and outside for 62 ms from 2.67 s, about 0.3 s before the fall
(docs/benchmarks.md).
A reading that is not finite is not published (``nonfinite_margin``); a tick without an IMU
reading is not computed (``imu_missing``).

A ``gait_command`` (geometry_msgs/Vector3Stamped: S, T) switches to another synergy of
``synergy_library`` at the step boundary where the function generators switch, by the larger
share of the blend (programs.dominant); the frozen models of every synergy are computed when
the node starts (about a second per 1000 samples).

Timing: with ``sync`` (launch_graph sets it in lock-step) the node computes tick k only once
it holds that tick's ``joint_states``, ``imu`` and ``foot_forces``, stamped t_k, in whatever
order they arrive; without it on each ``joint_states`` with the newest of the others.  It is an
observer: no node waits for its margin, so in lock-step it may fall behind without holding
the plant.

Topics: subscribes ``joint_states`` (sensor_msgs/JointState), ``imu`` (sensor_msgs/Imu),
``foot_forces`` (sensor_msgs/JointState as a stamped, named vector: [l_A, l_B, l_C, r_A, r_B,
r_C], N), ``gait_command``; publishes ``stability_margin`` (geometry_msgs/Vector3Stamped: x =
the frontal margin, y = the sagittal margin, z = the smaller of the two; header.stamp = the
tick's, header.frame_id = the anchor foot's body, ``l_foot`` or ``r_foot``).  QoS: reliable,
volatile, depth 100 (QOS_CONTROL).
"""

from __future__ import annotations

from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import Vector3Stamped
import numpy as np
from sensor_msgs.msg import Imu, JointState

from ..blocks.margin import COEFFICIENT, MarginMonitor
from ..blocks.transducer import LOAD_THRESHOLD
from ..plant.model import BipedModel
from ..synthesis.stability import EDGE_SOURCES, FIELDS, PLANES, RULES
from .common import (BipedNode, check_foot_forces, check_imu, check_joint_states,
                     count_sequence, load_synergy, ParameterSpec, QOS_CONTROL, run_node,
                     stamp_ns, stamp_seconds, TickJoin, TickSequence)
from .programs import dominant, make_schedule, switch_to

PARAMS = (
    ParameterSpec('synergy_file', '', 'synergy.npz (the program whose margin is watched)',
                  read_only=True),
    ParameterSpec('coefficient', COEFFICIENT, 'the margin coefficient of Fig. 14 (the dashed '
                  'line; Fig. 13 by caption): WARN below it, ERROR below 0, in (0, 1)',
                  lo=0.0, hi=1.0),
    ParameterSpec('persistence', 0.06, 's of consecutive ticks the margin must stay below the '
                  'coefficient (below 0) for a WARN (an ERROR); 0: any tick', lo=0.0, hi=10.0),
    ParameterSpec('edges', 'pads', 'foot edges of Fig. 12: the transducer pads (the only '
                  'contacts) or the foot outline', choices=EDGE_SOURCES, read_only=True),
    ParameterSpec('field', 'inertial', "frozen model of Fig. 12: with the gait's inertial "
                  'forces, or gravity alone (the very slow gait)', choices=FIELDS,
                  read_only=True),
    ParameterSpec('rule', 'paper', 'eqs. 72-74 as printed (paper) or with the landings on '
                  'the other edge (impacts)', choices=RULES, read_only=True),
    ParameterSpec('clearance', 0.008, 'm; the one-foot model applies where the programmed '
                  'ZMP lies at least this far inside the edges (default the pad radius)',
                  lo=0.0, hi=0.1, read_only=True),
    ParameterSpec('threshold', LOAD_THRESHOLD, 'N; a pad below it is unloaded', lo=0.0,
                  hi=1e4),
    ParameterSpec('sync', False, "compute a tick only with that tick's imu and foot_forces "
                  '(lock-step); false: with the newest', read_only=True),
    ParameterSpec('t0', 0.0, 'clock time (s) of the first left heel strike: the gait start',
                  lo=0.0, hi=1e9, read_only=True),
    ParameterSpec('synergy_library', '', 'comma-separated synergy files of other (S, T) that '
                  'gait_command may select', read_only=True),
)


def _coefficient_inside(p: dict) -> str | None:
    c = p['coefficient']
    return None if 0.0 < c < 1.0 else f'coefficient must lie in (0, 1), got {c}'


class StabilityMonitor(BipedNode):
    """Publish the stability margin of the measured state per tick (eqs. 68-74, Fig. 14)."""

    rules = (_coefficient_inside,)

    def __init__(self, **kwargs):
        """Declare the parameters, precompute the frozen models, subscribe and publish."""
        super().__init__('stability_monitor', PARAMS, **kwargs)
        if not self.p['synergy_file']:
            raise ValueError('parameter synergy_file is required')
        self.synergy = load_synergy(self.p['synergy_file'])
        self.bm = BipedModel()
        self.schedule, self.library = make_schedule(self)
        self.monitors = {}
        for syn in [self.synergy] + self.library:      # the frozen models come from the model
            syn.check_biped(self.bm.params, "the stability monitor's model")
            self.monitors[id(syn)] = MarginMonitor(
                syn, self.bm, self.p['edges'], self.p['field'], self.p['rule'],
                self.p['clearance'])
        self.switch_time = None
        self.imu = None            # (gyro (3,), quaternion w x y z (4,))
        self.forces = None         # the six pad forces
        self.join = TickJoin(self, ('imu', 'forces'), 'conflicting_inputs')  # sync
        self.ticks = 0
        self.sequence = TickSequence()
        self.newest_ns = None      # the newest tick (gait commands stamped before it: late)
        self.last = None           # (clock time, MarginReading) of the newest tick
        self.window = None         # (smallest margin, plane, clock time) since the last report
        self.runs = {}             # 'warn'/'error' -> [start, smallest, plane, counted] or None
        self.alarm = None          # (level, smallest margin, plane, start) of a run that lasted
        self.counters.update(imu_missing=0, forces_missing=0, late_states=0, early_states=0,
                             repeated_ticks=0, resyncs=0, conflicting_inputs=0,
                             dropped_future=0, nonfinite_margin=0, below_coefficient=0,
                             outside=0, unloaded_ticks=0, warn_episodes=0, error_episodes=0)
        self.pub = self.create_publisher(Vector3Stamped, 'stability_margin', QOS_CONTROL)
        self.create_subscription(Imu, 'imu', self.on_imu, QOS_CONTROL)
        self.create_subscription(JointState, 'foot_forces', self.on_forces, QOS_CONTROL)
        self.create_subscription(JointState, 'joint_states', self.on_state, QOS_CONTROL)
        self.create_subscription(Vector3Stamped, 'gait_command', lambda m: switch_to(self, m),
                                 QOS_CONTROL)
        self.report_timer = self.create_timer(1.0, self.report)

    # ------------------------------------------------------------------ inputs
    def on_imu(self, msg: Imu) -> None:
        """Keep the newest gyro rate and trunk orientation (synced: by tick)."""
        checked = check_imu(msg)
        if isinstance(checked, str):
            return self.reject(checked)
        self.imu = checked
        self._arrived('imu', msg, checked)

    def on_forces(self, msg: JointState) -> None:
        """Keep the newest six pad forces (synced: by tick)."""
        checked = check_foot_forces(msg)
        if isinstance(checked, str):
            return self.reject(checked)
        self.forces = checked
        self._arrived('forces', msg, checked)

    def on_state(self, msg: JointState) -> None:
        """One control tick: publish the margin of its state."""
        checked = check_joint_states(msg)
        if isinstance(checked, str):
            return self.reject(checked)
        q, dq = checked
        kind = count_sequence(self, self.sequence, stamp_ns(msg.header.stamp))
        if kind in ('late', 'early'):
            return
        if kind == 'repeat':                # the lock-step plant's stall: answered already
            self.counters['repeated_ticks'] += 1
            return
        if self.p['sync']:
            self._arrived('state', msg, (q, dq, msg.header.stamp))
            return
        if self.imu is None:
            self.counters['imu_missing'] += 1
            return
        if self.forces is None:
            self.counters['forces_missing'] += 1
        self._publish(q, dq, self.imu, self.forces, msg.header.stamp)

    def _arrived(self, kind: str, msg, value) -> None:
        """Sync mode: file ``value`` under its tick and compute that tick once it is complete."""
        if not self.p['sync']:
            return
        ns = stamp_ns(msg.header.stamp)
        if kind == 'state':
            self.join.wait(ns, value)
        elif not self.join.file(kind, ns, value, self.newest_ns):
            return
        kinds = ('imu', 'forces')
        for ns, (q, dq, stamp) in self.join.ready(kinds):   # in the order of the ticks
            imu, forces = self.join.take(ns, kinds)
            self._publish(q, dq, imu, forces, stamp)

    # ------------------------------------------------------------------ the margin
    def compute(self, t: float, q, dq, imu, forces):
        """Return the :class:`MarginReading` at clock time ``t`` (gyro, quaternion in ``imu``)."""
        syn, tg = dominant(self.schedule, t)
        gyro, quat = imu
        return self.monitors[id(syn)].reading(tg, q, dq, gyro, quat, forces,
                                              self.p['threshold'])

    def _publish(self, q, dq, imu, forces, stamp) -> None:
        """Compute the margin of the tick at ``stamp``; publish it if it is finite."""
        t = stamp_seconds(stamp)
        r = self.compute(t, q, dq, imu, forces)
        if not r.finite():
            self.counters['nonfinite_margin'] += 1
            self.last_rejection = f'a margin that is not finite at t = {t:.3f} s (not published)'
            return
        self.ticks += 1
        self.last = (t, r)
        z = r.smallest
        if z < self.p['coefficient']:
            self.counters['below_coefficient'] += 1
        if z < 0.0:
            self.counters['outside'] += 1
        if r.unloaded and r.applies.any():
            self.counters['unloaded_ticks'] += 1
        plane = PLANES[int(np.argmin(r.margin))]
        if self.window is None or z < self.window[0]:
            self.window = (z, plane, t)
        self._episodes(t, z, plane)
        out = Vector3Stamped()
        out.header.stamp = stamp
        out.header.frame_id = f'{r.anchor}_foot'
        out.vector.x, out.vector.y, out.vector.z = float(r.margin[0]), float(r.margin[1]), z
        self.pub.publish(out)

    def _episodes(self, t: float, z: float, plane: str) -> None:
        """Track the runs below each limit; one that lasts ``persistence`` raises the level."""
        for limit, level, key in ((self.p['coefficient'], DiagnosticStatus.WARN, 'warn'),
                                  (0.0, DiagnosticStatus.ERROR, 'error')):
            run = self.runs.get(key)
            if z >= limit:
                self.runs[key] = None
                continue
            if run is None:
                run = self.runs[key] = [t, z, plane, False]
            elif z < run[1]:
                run[1], run[2] = z, plane
            if t - run[0] >= self.p['persistence'] - 1e-9:
                if not run[3]:
                    run[3] = True
                    self.counters[f'{key}_episodes'] += 1
                if self.alarm is None or level > self.alarm[0] or \
                        (level == self.alarm[0] and run[1] < self.alarm[1]):
                    self.alarm = (level, run[1], run[2], run[0])

    # ------------------------------------------------------------------ diagnostics
    def report(self) -> None:
        """Publish the diagnostics: the level from the smallest margin since the last report."""
        values = {'ticks': self.ticks, 'coefficient': self.p['coefficient'],
                  'switch_time': self.switch_time}
        level, message = DiagnosticStatus.OK, 'waiting for ticks'
        if self.last is not None:
            t, r = self.last
            values.update({
                'margin_frontal': f'{r.margin[0]:.6g}', 'margin_sagittal': f'{r.margin[1]:.6g}',
                'margin': f'{r.smallest:.6g}', 'xi_frontal': f'{r.xi[0]:.6g}',
                'xi_sagittal': f'{r.xi[1]:.6g}', 'xi_dot_frontal': f'{r.xi_dot[0]:.6g}',
                'xi_dot_sagittal': f'{r.xi_dot[1]:.6g}', 'anchor': r.anchor,
                'applies': ','.join(pl for pl, a in zip(PLANES, r.applies) if a) or 'none',
                'unloaded': ''.join(r.unloaded), 't': f'{t:.6g}'})
            message = 'ok'
        if self.window is not None:
            z, plane, t = self.window
            values.update(min_margin=f'{z:.6g}', min_margin_plane=plane,
                          min_margin_t=f'{t:.6g}')
            self.window = None
        if self.alarm is not None:
            level, z, plane, t = self.alarm
            lasted = f"for {self.p['persistence']:g} s or more from t = {t:.3f} s"
            if level == DiagnosticStatus.ERROR:
                message = f'outside the stable region: margin {z:.3g} ({plane}) {lasted}'
            else:
                message = (f"margin {z:.3g} below the coefficient {self.p['coefficient']:g} "
                           f'({plane}) {lasted}')
            self.alarm = None
        self.publish_diagnostics(level, message, values)


def main(args=None) -> int:
    """Run the stability_monitor node."""
    return run_node(StabilityMonitor, args, __doc__, PARAMS)


if __name__ == '__main__':
    raise SystemExit(main())
