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

"""synergy_replanner: a new ideal synergy for a large deviation, and the return (eqs. 40-67).

The first control method of the paper for deviations beyond what the compensating moments
should handle: choose the member of the (S, T) family nearest the measured external synergy
(eqs. 41-44, 53-57), switch the function generators to it, and bring them back to the nominal
(S°, T°) step by step along eq. 45, ``p* = p^A + lambda (p° - p^A)``.  The synergies come from
a library synthesized ahead (``synthesize_gait --library``); the families of eq. 52 are
formed from it at start, so a tick costs a schedule evaluation and a window update
(:class:`biped_control.blocks.replanner.Replanner` has the method).

It is an observer: each ``joint_states`` message (one tick) is compared with the program the
generators play (its mirror of their schedule), with the anchor foot's tipping from the newest
``imu``; over the last ``window`` s of flat single support, an RMS of beta - beta* above
``threshold`` rad (or, with ``margin_threshold`` > 0, a ``stability_margin`` below it)
triggers a decision; the plan's gait commands are published ``lead`` s ahead of their stamps,
one per step, so every follower switches at the same step boundary.  The plant never waits
for it.

Every gait follower (function generators, load feedforward, transducer block, compensator)
must hold the library's synergies in its ``synergy_library`` (launch_graph's node plan does
that when the graph file's ``replanner`` is set).  A gait_command from another node (an
operator's change of S and T) is mirrored and becomes the new nominal.

Topics: subscribes ``joint_states`` (sensor_msgs/JointState), ``imu`` (sensor_msgs/Imu),
``gait_command`` (geometry_msgs/Vector3Stamped, to mirror the others'), ``stability_margin``
(geometry_msgs/Vector3Stamped, z = the smaller margin; used with ``margin_threshold`` > 0);
publishes ``gait_command`` (geometry_msgs/Vector3Stamped: x = S, y = T, stamp = from when),
all QOS_CONTROL, and ``/diagnostics`` with (S, T) now, lambda, the deviation, the library's
coverage and the counters.
"""

from __future__ import annotations

import json
from pathlib import Path

from geometry_msgs.msg import Vector3Stamped
import numpy as np
from sensor_msgs.msg import Imu, JointState

from ..blocks.replanner import Replanner, ReplannerParams
from .common import (BipedNode, check_imu, check_joint_states, count_sequence, load_synergy,
                     ParameterSpec, QOS_CONTROL, run_node, stamp_msg, stamp_ns,
                     TickSequence, valid_stamp_ns, VALUE_LIMIT)
from .programs import library_files

_D = ReplannerParams()

PARAMS = (
    ParameterSpec('synergy_file', '', 'the nominal synergy.npz: p° = (S°, T°) of eq. 45',
                  read_only=True),
    ParameterSpec('library', '', 'the synergy library: its index.json (synthesize_gait '
                  '--library) or comma-separated synergy files', read_only=True),
    ParameterSpec('synergy_library', '', 'comma-separated synergy files of other (S, T) that '
                  'another gait_command may select (as the generators have)', read_only=True),
    ParameterSpec('t0', 0.0, 'clock time (s) of the first left heel strike: the gait start',
                  lo=0.0, hi=1e9, read_only=True),
    ParameterSpec('threshold', _D.threshold, 'RMS (rad) of measured minus programmed external '
                  'angles over the window that triggers a new ideal synergy; 0: off',
                  lo=0.0, hi=10.0),
    ParameterSpec('margin_threshold', _D.margin_threshold, 'a stability_margin (z) below this '
                  'triggers too; 0: off', lo=0.0, hi=10.0),
    ParameterSpec('window', _D.window, 'seconds of flat single support the RMS and eqs. 53-57 '
                  'use', lo=0.01, hi=1.0, read_only=True),
    ParameterSpec('min_samples', _D.min_samples, 'fewest ticks of a window to decide on',
                  lo=2, hi=10000, read_only=True),
    ParameterSpec('return_steps', _D.return_steps, 'eq. 45: lambda from 0 to 1 over this many '
                  'steps', lo=1, hi=100),
    ParameterSpec('hold_steps', _D.hold_steps, 'steps after a return to p° during which '
                  'nothing triggers', lo=0, hi=1000),
    ParameterSpec('lead', _D.lead, 'seconds of sim time a gait_command is sent ahead of its '
                  'stamp', lo=0.002, hi=1.0),
    ParameterSpec('c0', _D.c0, 'eq. 41 weight of the angle deviation', lo=0.0, hi=1e6),
    ParameterSpec('c1', _D.c1, 'eq. 41 weight of the rate deviation (s)', lo=0.0, hi=1e6),
    ParameterSpec('angles', _D.angles, 'comma-separated external angles the criterion of eqs. '
                  '53-57 sums over (empty: all)', read_only=True),
    ParameterSpec('enabled', True, 'send gait commands (false: watch and report only)'),
    ParameterSpec('result_file', '', 'write the record (decisions, commands, counters) to '
                  'this JSON file when the node ends; empty: none (launch_graph sets it in '
                  'processes mode)', read_only=True),
)


def _weights_rule(p: dict) -> str | None:
    if p['c0'] == 0 and p['c1'] == 0:
        return 'c0 and c1 must not both be zero (eq. 41)'
    return None


def load_library(spec: str):
    """Return (SynergyLibrary, [the loaded synergies of its available points], coverage).

    ``spec``: an index file (``.json``) or comma-separated synergy files.  ValueError naming
    the file when it is missing, corrupt or has no plausible synergy.
    """
    from ..synthesis.replanning import SynergyLibrary
    spec = spec.strip()
    if not spec:
        raise ValueError('parameter library is required (an index.json or synergy files)')
    try:
        if spec.endswith('.json'):
            if not Path(spec).is_file():
                raise ValueError(f'{spec}: no such library index (synthesize_gait --library)')
            lib = SynergyLibrary.from_index(spec)
        else:
            lib = SynergyLibrary.from_files([p.strip() for p in spec.split(',') if p.strip()])
        cov = lib.coverage()
    except (OSError, KeyError, TypeError) as exc:
        raise ValueError(f'library {spec}: {type(exc).__name__}: {exc}') from None
    syns = [load_synergy(str(q.path)) for q in lib.points if q.available]
    return lib, syns, cov


class SynergyReplanner(BipedNode):
    """Send the gait commands of a new ideal synergy and of the return to p° (eqs. 40-67)."""

    rules = (_weights_rule,)

    def __init__(self, **kwargs):
        """Declare the parameters, load the synergies and the library, subscribe, publish."""
        super().__init__('synergy_replanner', PARAMS, **kwargs)
        if not self.p['synergy_file']:
            raise ValueError('parameter synergy_file is required')
        self.synergy = load_synergy(self.p['synergy_file'])
        self.lib, lib_syns, self.coverage = load_library(self.p['library'])
        others = [load_synergy(p) for p in library_files(self.p['synergy_library'])]
        self.block = Replanner(self.synergy, self.lib, lib_syns + others, self.p['t0'],
                               self._params())
        self.imu = None
        self.sequence = TickSequence()
        self.newest_ns = None
        self.own = set()            # (stamp ns, S, T) of the commands this node sent
        self.counters.update(late_states=0, early_states=0, resyncs=0, imu_missing=0,
                             own_commands=0)
        self.pub = self.create_publisher(Vector3Stamped, 'gait_command', QOS_CONTROL)
        self.create_subscription(Imu, 'imu', self.on_imu, QOS_CONTROL)
        self.create_subscription(Vector3Stamped, 'stability_margin', self.on_margin,
                                 QOS_CONTROL)
        self.create_subscription(Vector3Stamped, 'gait_command', self.on_gait_command,
                                 QOS_CONTROL)
        self.create_subscription(JointState, 'joint_states', self.on_state, QOS_CONTROL)
        self.create_timer(1.0, self._diagnostics)
        cov = self.coverage
        self.get_logger().info(
            f"p° = S {self.synergy.meta['S']:g}, T {self.synergy.period:g} s; library "
            f'{len(cov.available)} synergies, S {cov.S_range[0]:g}..{cov.S_range[1]:g}, '
            f'T {cov.T_range[0]:g}..{cov.T_range[1]:g} s'
            + (f', {len(cov.missing) + len(cov.implausible)} grid points without a plausible '
               'synergy' if not cov.complete else '')
            + (f'; suspended: {self.block.suspended}' if self.block.suspended else ''))

    def _params(self) -> ReplannerParams:
        p = self.p
        return ReplannerParams(threshold=p['threshold'], margin_threshold=p['margin_threshold'],
                               window=p['window'], min_samples=p['min_samples'],
                               return_steps=p['return_steps'], lead=p['lead'], c0=p['c0'],
                               c1=p['c1'], hold_steps=p['hold_steps'], angles=p['angles'])

    def _on_set(self, params):
        """Apply a change of the run-time parameters to the block too."""
        res = super()._on_set(params)
        if res.successful and hasattr(self, 'block'):
            self.block.p = self._params()
        return res

    def on_imu(self, msg: Imu) -> None:
        """Keep the newest gyro rate and trunk orientation (the anchor foot's tipping)."""
        checked = check_imu(msg)
        if isinstance(checked, str):
            return self.reject(checked)
        self.imu = checked

    def on_margin(self, msg: Vector3Stamped) -> None:
        """Keep the newest stability margin (z: the smaller of the two)."""
        z = msg.vector.z
        if not abs(z) <= VALUE_LIMIT:
            return self.reject('stability_margin: NaN, inf or an implausible margin')
        ns = valid_stamp_ns(msg.header.stamp)
        if ns is None:
            return self.reject('stability_margin: stamp before 0 or nanosec >= 1e9')
        self.block.observe_margin(ns / 1e9, z)

    def on_gait_command(self, msg: Vector3Stamped) -> None:
        """Mirror a gait command of another node (ours come back too: skipped)."""
        S, T = msg.vector.x, msg.vector.y
        if not (np.isfinite(S) and np.isfinite(T)):
            return self.reject('gait_command: NaN or inf')
        ns = valid_stamp_ns(msg.header.stamp)
        if ns is None:
            return self.reject('gait_command: stamp before 0 or nanosec >= 1e9')
        key = (ns, round(S, 9), round(T, 9))
        if key in self.own:
            self.own.discard(key)
            self.counters['own_commands'] += 1
            return None
        if self.newest_ns is not None and ns < self.newest_ns:
            return self.reject(f'gait_command: stamped t = {ns / 1e9:.3f} s, before the clock '
                               f'{self.newest_ns / 1e9:.3f} s')
        why = self.block.follow(ns / 1e9, S, T)
        if why:
            return self.reject(f'gait_command: {why}')
        self.get_logger().info(f'followed a gait command: S = {S:g}, T = {T:g} stamped '
                               f'{ns / 1e9:.3f} s (the new nominal)')
        return None

    def on_state(self, msg: JointState) -> None:
        """One tick: update the window; decide when triggered; send the commands now due."""
        checked = check_joint_states(msg)
        if isinstance(checked, str):
            return self.reject(checked)
        q, dq = checked
        ns = stamp_ns(msg.header.stamp)
        if count_sequence(self, self.sequence, ns) != 'next':
            return None
        t = ns / 1e9
        if self.imu is None:
            self.counters['imu_missing'] += 1
            self.block.observe(t, q, dq)
        else:
            self.block.observe(t, q, dq, *self.imu)
        if not self.p['enabled']:
            return None
        why = self.block.triggered(t)
        if why:
            dec = self.block.decide(t, why)
            if dec is not None:
                pts = ', '.join(f'({c.S:g}, {c.T:g})' for c in dec.commands)
                self.get_logger().info(
                    f't = {t:.3f} s: {why}; p^A = (S {dec.p_a[0]:.3f}, T {dec.p_a[1]:.3f}) '
                    f'-> {pts} from t = {dec.commands[0].t_switch:.3f} s')
        for cmd in self.block.due(t):
            out = Vector3Stamped()
            cns = int(round(cmd.stamp * 1e9))
            out.header.stamp = stamp_msg(cns)
            out.vector.x, out.vector.y = float(cmd.S), float(cmd.T)
            self.own.add((cns, round(out.vector.x, 9), round(out.vector.y, 9)))
            self.pub.publish(out)
        return None

    def record(self) -> dict:
        """Return what the node did: its decisions, the commands sent, the counters."""
        b = self.block
        return {'decisions': [{'t': d.t, 'why': d.why, 'deviation': d.deviation,
                               'p_a': [float(x) for x in d.p_a],
                               'p_start': [float(x) for x in d.p_start],
                               'commands': len(d.commands)} for d in b.decisions],
                'commands': [{'sent': c.sent, 'stamp': c.stamp, 'S': c.S, 'T': c.T,
                              'lambda': c.lam, 't_switch': c.t_switch} for c in b.history],
                'counters': {**self.counters, **b.counters},
                'max_deviation': b.max_deviation,
                'coverage': {'S_range': list(self.coverage.S_range),
                             'T_range': list(self.coverage.T_range),
                             'available': len(self.coverage.available)}}

    def destroy_node(self) -> None:
        """Write the record to ``result_file`` (if set), then destroy the node."""
        path = self.p.get('result_file') if hasattr(self, 'block') else None
        if path:
            try:
                Path(path).write_text(json.dumps(self.record(), indent=2))
            except OSError as exc:
                self.get_logger().error(f'result_file {path}: {exc}')
        super().destroy_node()

    def _diagnostics(self) -> None:
        t = self.newest_ns / 1e9 if self.newest_ns is not None else 0.0
        st = self.block.status(t)
        self.counters.update({k: v for k, v in st.items()
                              if k in self.block.counters})
        self.publish_diagnostics(values={k: v for k, v in st.items()
                                         if k not in self.block.counters})


def main(args=None) -> int:
    """Run the synergy_replanner node."""
    return run_node(SynergyReplanner, args, __doc__, PARAMS)


if __name__ == '__main__':
    raise SystemExit(main())
