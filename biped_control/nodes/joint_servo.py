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

"""joint_servo: the position loop of one pneumatic phi_j-servo of Fig. 18.

Input: the position command u = phi_j(t) + K_j(t) — the function generator's program plus the
equivalent input of the load feedforward — and the compensating moment dM_j of the
compensator (eq. 30); output: the valve demand ``kp (u - phi) + dM`` [N m]
(biped_control.blocks.servo.valve_demand) for the angle phi received.  The rest of the servo,
the tachometer loop ``- kd phi'``, the pressure lag and the saturation, is the drive's: it
acts on the drive's own rate of the instant and is simulated with the plant
(plant_simulator; biped_control.blocks.servo says why).  The servo parameters (bandwidth_hz,
zeta, tau_a, tau_max) must therefore be the plant's and the load feedforward's too, as
launch_graph passes them.  One instance per drive: the six leg joints and, as further
instances of the same executable, the trunk (psi) and frontal (theta) drives.  With
``joints`` (a comma-separated list of drives) one instance is a bank of servos: the same
position loop for each drive named, answering each tick with one message for all of them
(the graph's ``servo_bank``: one delivery of the joint state, the dM and the demands per tick
instead of one per drive, which is what the real-time graph needs; docs/architecture.md).

Each joint state message is one control tick: the servo evaluates the program windows at the
message's stamp and publishes the demand stamped with the same time (so that a lock-step
plant can match it to the tick).
Bad messages (NaN or inf, wrong lengths, unknown joint names, windows that do not cover the
tick) are rejected, counted and logged; the servo keeps its last good data.

Topics: subscribes ``joint_states`` (sensor_msgs/JointState), ``program/<joint>`` (for each
drive) and ``feedforward`` (trajectory_msgs/JointTrajectory), ``compensation``
(sensor_msgs/JointState, effort = dM per drive); publishes ``joint_commands``
(sensor_msgs/JointState, name = the drives, effort = their valve demands, N m; velocity =
the demands' rates over the next tick, N m/s, blocks.servo.demand_rate: what a real-time
plant holds a demand with when the next has not arrived in time).
"""

from __future__ import annotations

from array import array
import math

from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from ..names import COORDS
from ..blocks.program import ProgramWindow
from ..blocks.servo import demand_rate, valve_demand
from ..params import load_limits
from .common import (BipedNode, bounded, load_synergy, ParameterSpec,
                     POSITION_LIMIT, QOS_CONTROL, QOS_PROGRAM, RATE_LIMIT, run_node,
                     STORE_HORIZON_NS, TickJoin, valid_stamp_ns, VALUE_LIMIT)
from . import cdr
from .programs import SERVO_PARAMS, servo_bank

PARAMS = (
    ParameterSpec('synergy_file', '', 'synergy.npz (for the reflected inertia of the drive)',
                  read_only=True),
    ParameterSpec('joint', '', 'the drive this servo positions (required unless joints)',
                  read_only=True, choices=('',) + COORDS),
    ParameterSpec('joints', '', 'a bank: the drives this servo positions, comma-separated '
                  '(instead of joint; one message per tick for all of them)', read_only=True),
    ParameterSpec('control_period', 0.002, 'nominal tick (s), used for the first tick',
                  lo=1e-4, hi=0.1),
    ParameterSpec('use_feedforward', True, 'superimpose K_j(t) on phi_j(t)'),
    ParameterSpec('use_compensation', True, 'add the compensating moment dM_j'),
    ParameterSpec('sync_compensation', False, 'with use_compensation: answer a tick only once '
                  'the dM stamped with it has arrived (lock-step); false: use the newest dM',
                  read_only=True),
) + SERVO_PARAMS

#: A tick more than MAX_GAP control periods (at least MIN_GAP_NS) after the last one
#: answered is "early"; one before it "late": neither is answered (they are
#: counted).  RESYNC consecutive such ticks, each after the previous by at most that gap (a
#: restarted plant, a stream that really jumped), make the servo follow the new sequence.
MAX_GAP = 10
MIN_GAP_NS = 100_000_000          # at least 0.1 s: a control_period set too small is no trap
RESYNC = 5
_N8 = len(COORDS)
_COORD_SET = frozenset(COORDS)
_COORD_LIST = list(COORDS)
#: Program windows a servo holds per stream (the newest that covers a tick is used).
WINDOWS = 4


def _window(w: cdr.Window, column: int) -> ProgramWindow:
    # knot times in integer ns, then seconds: one knot is the same float in every window
    return ProgramWindow((w.stamp_ns + w.times_ns) / 1e9, w.positions[:, column],
                         w.velocities[:, column])


def read_window(data, n: int | None = None) -> cdr.Window | str:
    """Return the checked window of ``n`` drives in ``data``, or why it is refused.

    ``n``: the drives each point must hold (None: as many as the window names).
    ``data``: the CDR bytes of a JointTrajectory (the servo's raw subscriptions; numpy reads
    the windows the generators publish, rclpy anything else) or a JointTrajectory object.
    """
    w = cdr.decode(data) if isinstance(data, bytes) else None
    if w is None:
        if isinstance(data, bytes):
            try:
                data = deserialize_message(data, JointTrajectory)
            except Exception as exc:        # noqa: B902 - any undecodable payload is refused
                return f'not a JointTrajectory ({type(exc).__name__})'
        w = cdr.from_message(data, len(data.joint_names) if n is None else n)
        if isinstance(w, str):
            return w
    return cdr.check(w, len(w.names) if n is None else n, POSITION_LIMIT, RATE_LIMIT) or w


class WindowStore:
    """The few newest program windows of one stream, keyed by their start (ns).

    A window that ends before the last tick answered (stale, e.g. stamped 0) or starts more
    than STORE_HORIZON_NS after it (far future) is refused; beyond WINDOWS the window whose
    start lies farthest from the last tick goes.  So one bad window never replaces the good
    ones: the servo keeps answering from whichever window covers its tick.
    """

    def __init__(self):
        """Start empty."""
        self.by_start = {}
        self.newest = None

    def add(self, start_ns: int, win: ProgramWindow, ref_ns: int | None) -> str | None:
        """File ``win``; return why it is refused, or None.  ``ref_ns``: the last tick."""
        if ref_ns is not None:
            if win.t[-1] * 1e9 < ref_ns:
                return 'stale window (it ends before the last tick answered)'
            if start_ns > ref_ns + STORE_HORIZON_NS:
                return f'window starts more than {STORE_HORIZON_NS / 1e9:g} s after the tick'
            for k in [k for k, w in self.by_start.items() if w.t[-1] * 1e9 < ref_ns]:
                del self.by_start[k]
        self.by_start[start_ns] = win
        ref = start_ns if ref_ns is None else ref_ns
        while len(self.by_start) > WINDOWS:
            del self.by_start[max(self.by_start, key=lambda k: abs(k - ref))]
        self.newest = win
        return None

    def covering(self, t: float) -> ProgramWindow | None:
        """Return the window with the latest start that covers ``t`` (s), or None."""
        best, best_start = None, None
        for k, w in self.by_start.items():
            if (best_start is None or k > best_start) and w.covers(t):
                best, best_start = w, k
        return best


def _drives(joint: str, joints: str) -> list:
    """Return the drives of ``joint`` or ``joints`` (comma-separated); ValueError if bad."""
    if joints.strip():
        if joint:
            raise ValueError('set joint or joints, not both')
        names = [j.strip() for j in joints.split(',') if j.strip()]
        bad = [j for j in names if j not in COORDS]
        if bad or len(set(names)) != len(names):
            raise ValueError(f'joints: drives of {", ".join(COORDS)}, each once; got {joints!r}')
        return names
    if not joint:
        raise ValueError('parameter joint (or joints) is required')
    return [joint]


class JointServo(BipedNode):
    """Track u = phi_j + K_j with a reasonable-gain servo; publish the valve demand."""

    def __init__(self, **kwargs):
        """Declare the parameters, build the servo model, subscribe and publish."""
        super().__init__('joint_servo', PARAMS, **kwargs)
        if not self.p['synergy_file']:
            raise ValueError('parameter synergy_file is required')
        syn = load_synergy(self.p['synergy_file'])
        self.joints = _drives(self.p['joint'], self.p['joints'])
        self.joint = self.joints[0]
        self.ks = [COORDS.index(j) for j in self.joints]
        self.k = self.ks[0]
        bank = servo_bank(self, syn)                        # the drive has kd, tau_a
        self.kps = [float(bank.kp[k]) for k in self.ks]
        self.kp = self.kps[0]
        self.limit = load_limits().max_torque        # what the plant accepts
        self.demand = math.nan                              # the last demand published (the
        self.demands = [math.nan] * len(self.joints)        # first drive's; all drives')
        self.program_stores = {j: WindowStore() for j in self.joints}
        self.feedforward_stores = {j: WindowStore() for j in self.joints}
        self.dMs = (0.0,) * len(self.joints)
        self.join = TickJoin(self, ('dM',), 'conflicting_compensation')   # sync_compensation
        self.ns_prev = None        # stamp (ns) of the last tick answered
        self.ns_seen = None        # stamp (ns) of the newest tick in sequence (answered or not)
        self.answered = None       # (phi, dphi) of that tick
        self._odd = []             # stamps of consecutive late / early ticks (resync)
        self.last = None
        self.ticks = 0
        self.counters.update(program_missing=0, feedforward_missing=0, repeated_ticks=0,
                             conflicting_states=0, late_states=0, early_states=0, resyncs=0,
                             conflicting_compensation=0, dropped_future=0)
        self.cmd = self.create_publisher(JointState, 'joint_commands', QOS_CONTROL)
        self._out = JointState(name=list(self.joints))
        for j in self.joints:
            self.create_subscription(JointTrajectory, f'program/{j}',
                                     lambda msg, j=j: self.on_program(msg, j), QOS_PROGRAM,
                                     raw=True)
        self.create_subscription(JointTrajectory, 'feedforward', self.on_feedforward,
                                 QOS_PROGRAM, raw=True)
        self.create_subscription(JointState, 'compensation', self.on_compensation, QOS_CONTROL)
        self.create_subscription(JointState, 'joint_states', self.on_state, QOS_CONTROL)
        self.create_timer(1.0, lambda: self.publish_diagnostics(
            values={'ticks': self.ticks, **({'demand': self.demand} if len(self.joints) == 1
                                            else {f'demand_{j}': d for j, d in
                                                  zip(self.joints, self.demands)})}))

    @property
    def program(self) -> ProgramWindow | None:
        """Return the (first) drive's newest accepted program window (None before the first)."""
        return self.program_stores[self.joint].newest

    @property
    def feedforward(self) -> ProgramWindow | None:
        """Return the (first) drive's newest accepted feedforward window (None before one)."""
        return self.feedforward_stores[self.joint].newest

    def on_program(self, data, joint: str | None = None) -> None:
        """Keep the function generator's newest windows (of ``joint``: the first drive).

        ``data``: the window's CDR bytes (the subscription is raw) or a JointTrajectory.
        """
        joint = joint or self.joint
        w = read_window(data, 1)
        if isinstance(w, str):
            return self.reject(f'program: {w}')
        if w.names != [joint]:
            return self.reject(f'program: for {w.names[:3]}, not [{joint}]')
        try:
            why = self.program_stores[joint].add(w.stamp_ns, _window(w, 0), self.ns_prev)
        except ValueError as exc:
            why = str(exc)
        if why is not None:
            self.reject(f'program: {why}')

    def on_feedforward(self, data) -> None:
        """Keep the load feedforward's newest windows (each drive's column)."""
        w = read_window(data)
        if isinstance(w, str):
            return self.reject(f'feedforward: {w}')
        names = w.names
        missing = [j for j in self.joints if j not in names]
        if missing or len(set(names)) != len(names):
            return self.reject(f'feedforward: without {missing[0] if missing else "?"}, or a '
                               'name twice')
        try:
            wins = [_window(w, names.index(j)) for j in self.joints]
        except ValueError as exc:
            return self.reject(f'feedforward: {exc}')
        refused = [self.feedforward_stores[j].add(w.stamp_ns, win, self.ns_prev)
                   for j, win in zip(self.joints, wins)]
        why = next((r for r in refused if r is not None), None)   # one window, one reason
        if why is not None:
            self.reject(f'feedforward: {why}')

    def on_compensation(self, msg: JointState) -> None:
        """Keep the newest compensating moment of this drive (and, synced, by its tick)."""
        names = msg.name
        effort = msg.effort
        if names == _COORD_LIST and len(effort) == _N8:     # the compensator's message
            v = tuple(effort[k] for k in self.ks)
        else:
            names = list(names)
            if len(effort) != len(names) or any(j not in names for j in self.joints) \
                    or len(set(names)) != len(names) or not _COORD_SET.issuperset(names):
                return self.reject('compensation: names (drives, each once) and efforts do '
                                   'not match')
            v = tuple(effort[names.index(j)] for j in self.joints)
        if not bounded(effort, VALUE_LIMIT):           # any drive's: a corrupt message
            return self.reject('compensation: NaN, inf or implausible dM')
        ns = valid_stamp_ns(msg.header.stamp)
        if ns is None:
            return self.reject('compensation: stamp before 0 or nanosec >= 1e9')
        if not self._synced():
            self.dMs = v
            return
        if self.ns_prev is not None and ns <= self.ns_prev:
            return                             # a tick already answered: nothing to do
        if not self.join.file('dM', ns, v, self.ns_seen):
            return
        self.dMs = v
        self._drain()                          # the parked ticks it completes, in order

    def _synced(self) -> bool:
        return self.p['sync_compensation'] and self.p['use_compensation']

    def _sequence(self, ns: int, phi: float, dphi: float) -> bool:
        """Return whether tick ``ns`` is the next one to answer (else it is handled here).

        A repeated tick (the lock-step plant re-publishes one it waits for) gets the same
        answer again without stepping the model; one with other values than the first is
        counted as conflicting and gets the same answer.  A late or early tick is counted
        and not answered.
        """
        prev = self.ns_prev
        if prev is None:
            return True
        if ns == prev:
            key = 'repeated_ticks' if (phi, dphi) == self.answered else 'conflicting_states'
            self.counters[key] += 1
            if self.last is not None:
                self.cmd.publish(self.last)
            return False
        gap = max(MAX_GAP * int(round(self.p['control_period'] * 1e9)), MIN_GAP_NS)
        if prev < ns <= prev + gap:
            self._odd = []
            return True
        odd = self._odd
        if odd and odd[-1] < ns <= odd[-1] + gap:
            odd.append(ns)
        else:
            self._odd = odd = [ns]
        if len(odd) >= RESYNC:
            self.counters['resyncs'] += 1
            self.get_logger().warning(f'joint_states: followed a new tick sequence at '
                                      f't = {ns / 1e9:.3f} s (was {prev / 1e9:.3f} s)')
            self._odd = []
            self.ns_prev = self.ns_seen = None
            self.join = TickJoin(self, ('dM',), 'conflicting_compensation')
            return True
        self.counters['late_states' if ns < prev else 'early_states'] += 1
        return False

    def on_state(self, msg: JointState) -> None:
        """One control tick: compute and publish the valve demand for the measured state.

        This runs once per tick in each of the 8 servos, so it is kept to plain floats
        (ProgramWindow.value, valve_demand) and one reused output message.
        """
        names = msg.name
        position, velocity = msg.position, msg.velocity
        n = len(names)
        if n != _N8 or len(position) != n or len(velocity) != n:
            return self.reject('joint_states: names (the 8 drives), positions and velocities '
                               'do not match')
        if names == _COORD_LIST:                        # the plant's order: each drive once
            idx = self.ks
        else:
            if not _COORD_SET.issuperset(names):
                return self.reject('joint_states: names (the 8 drives), positions and '
                                   'velocities do not match')
            if any(names.count(j) != 1 for j in self.joints):
                return self.reject('joint_states: NaN, inf, implausible angles or rates, or '
                                   'the drive named twice')
            idx = [names.index(j) for j in self.joints]
        phi = tuple(position[i] for i in idx)
        dphi = tuple(velocity[i] for i in idx)
        if not (bounded(position, POSITION_LIMIT) and bounded(velocity, RATE_LIMIT)):
            return self.reject('joint_states: NaN, inf, implausible angles or rates, or the '
                               'drive named twice')     # the whole state: one corrupt tick
        stamp = msg.header.stamp
        ns = valid_stamp_ns(stamp)
        if ns is None:
            return self.reject('joint_states: stamp before 0 or nanosec >= 1e9')
        if not self._sequence(ns, phi, dphi):
            return
        self._answer(ns, stamp, phi, dphi)

    def _answer(self, ns: int, stamp, phi: tuple, dphi: tuple) -> None:
        """Answer tick ``ns`` (checked and in sequence); synced, once its dM is in.

        ``phi``, ``dphi``: the angles and rates of the drives (``joints``), in their order.
        Synced (``sync_compensation``), the tick is parked and answered, in the order of the
        ticks, when its dM has arrived (``TickJoin``: a plant with ``pipeline`` has two ticks
        in flight).
        """
        self.ns_seen = ns
        if self._synced():
            self.join.wait(ns, (stamp, phi, dphi))
            self._drain()
            return
        self._command(ns, stamp, phi, dphi,
                      self.dMs if self.p['use_compensation'] else (0.0,) * len(self.joints))

    def _drain(self) -> None:
        """Answer the parked ticks whose dM is in, oldest first."""
        for ns, (stamp, phi, dphi) in self.join.ready(('dM',)):
            dM, = self.join.take(ns, ('dM',), keep=True)   # kept for a repeated tick
            self._command(ns, stamp, phi, dphi, dM)

    def _command(self, ns: int, stamp, phi: tuple, dphi: tuple, dM: tuple) -> None:
        """Compute and publish the valve demands of tick ``ns`` with the moments ``dM``."""
        t = ns / 1e9
        programs = [self.program_stores[j].covering(t) for j in self.joints]
        if None in programs:
            self.counters['program_missing'] += 1
            return
        dt = self.p['control_period']
        u = [w.value(t) for w in programs]
        u_next = [w.value(t + dt) for w in programs]
        if self.p['use_feedforward']:
            ffs = [self.feedforward_stores[j].covering(t) for j in self.joints]
            if None in ffs:
                self.counters['feedforward_missing'] += 1   # no answer: a lock-step plant
                return                                      # repeats the tick
            u = [a + w.value(t) for a, w in zip(u, ffs)]
            u_next = [a + w.value(t + dt) for a, w in zip(u_next, ffs)]
        taus = [valve_demand(kp, uj, pj, dj, self.limit)
                for kp, uj, pj, dj in zip(self.kps, u, phi, dM)]
        rates = [demand_rate(kp, uj, un, dt, vj)
                 for kp, uj, un, vj in zip(self.kps, u, u_next, dphi)]
        if not all(math.isfinite(x) for x in taus + rates):
            return self.reject('joint_states: the valve demand computed is not finite')
        self.demands = taus
        self.demand = taus[0]
        self.ns_prev, self.answered = ns, (phi, dphi)
        self.ticks += 1
        out = self._out
        out.effort = array('d', taus)
        out.velocity = array('d', rates)       # for a plant that must hold it (real time)
        out.header.stamp = stamp
        self.last = out
        self.cmd.publish(out)


def main(args=None) -> int:
    """Run the joint_servo node."""
    return run_node(JointServo, args, __doc__, PARAMS)


if __name__ == '__main__':
    raise SystemExit(main())
