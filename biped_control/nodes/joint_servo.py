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

"""joint_servo: one pneumatic phi_j-servo of Fig. 18 (biped_control.servo.PneumaticServo).

Input: the position command u = phi_j(t) + K_j(t) — the function generator's program plus the
equivalent input of the load feedforward — and the compensating moment dM_j of the
compensator (eq. 30); output: the joint torque.  One instance per drive: the six leg joints
and, as further instances of the same executable, the trunk (psi) and frontal (theta) drives.

Each joint state message is one control tick: the servo evaluates the program windows at the
message's stamp, steps its valve-and-lag model over the time since the last tick and publishes
the torque stamped with the same time (so that a lock-step plant can match it to the tick).
Bad messages (NaN or inf, wrong lengths, unknown joint names, windows that do not cover the
tick) are rejected, counted and logged; the servo keeps its last good data.

Topics: subscribes ``joint_states`` (sensor_msgs/JointState), ``program/<joint>`` and
``feedforward`` (trajectory_msgs/JointTrajectory), ``compensation`` (sensor_msgs/JointState,
effort = dM per drive); publishes ``joint_commands`` (sensor_msgs/JointState, name = [joint],
effort = [torque]).
"""

from __future__ import annotations

from array import array
import math

from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from ..model import COORDS
from ..program import ProgramWindow
from ..servo import PneumaticServo, ServoParams
from ..synergy import Synergy
from .common import BipedNode, ParameterSpec, QOS_CONTROL, QOS_PROGRAM, run_node, stamp_ns
from .load_feedforward import SERVO_PARAMS, servo_bank

PARAMS = (
    ParameterSpec('synergy_file', '', 'synergy.npz (for the reflected inertia of the drive)',
                  read_only=True),
    ParameterSpec('joint', 'l_knee', 'the drive this servo positions', read_only=True,
                  choices=COORDS),
    ParameterSpec('control_period', 0.002, 'nominal tick (s), used for the first tick',
                  lo=1e-4, hi=0.1),
    ParameterSpec('use_feedforward', True, 'superimpose K_j(t) on phi_j(t)'),
    ParameterSpec('use_compensation', True, 'add the compensating moment dM_j'),
    ParameterSpec('sync_compensation', False, 'with use_compensation: answer a tick only once '
                  'the dM stamped with it has arrived (lock-step); false: use the newest dM',
                  read_only=True),
) + SERVO_PARAMS


def _window(msg: JointTrajectory, column: int) -> ProgramWindow:
    # knot times in integer ns, then seconds: one knot is the same float in every window
    t0 = stamp_ns(msg.header.stamp)
    times = [(t0 + p.time_from_start.sec * 1_000_000_000 + p.time_from_start.nanosec) / 1e9
             for p in msg.points]
    q = [p.positions[column] for p in msg.points]
    dq = [p.velocities[column] for p in msg.points]
    return ProgramWindow(times, q, dq)


class JointServo(BipedNode):
    """Track u = phi_j + K_j with a reasonable-gain pneumatic servo; publish the torque."""

    def __init__(self, **kwargs):
        """Declare the parameters, build the servo model, subscribe and publish."""
        super().__init__('joint_servo', PARAMS, **kwargs)
        if not self.p['synergy_file']:
            raise ValueError('parameter synergy_file is required')
        syn = Synergy.load(self.p['synergy_file'])
        self.joint = self.p['joint']
        k = COORDS.index(self.joint)
        bank = servo_bank(self, syn)
        self.params = ServoParams(kp=float(bank.kp[k]), kd=float(bank.kd[k]),
                                  tau_a=self.p['tau_a'], tau_max=float(bank.tau_max[k]))
        # the valve starts at the nominal load of the first tick, as the plant is reset onto the
        # synergy (biped_control.plant.Plant.reset_from_synergy) with the drives at those loads
        self.servo = PneumaticServo(self.params, torque0=float(syn.loads[0, k]))
        self.k = k
        self.program = None
        self.feedforward = None
        self.dM = 0.0
        self.dM_at = {}            # sync_compensation: stamp ns -> dM of that tick
        self.waiting = {}          # sync_compensation: the tick waiting for its dM
        self.t_prev = None
        self.last = None
        self.ticks = 0
        self.counters.update(program_missing=0, feedforward_missing=0)
        self.cmd = self.create_publisher(JointState, 'joint_commands', QOS_CONTROL)
        self._out = JointState(name=[self.joint])
        self.create_subscription(JointTrajectory, f'program/{self.joint}', self.on_program,
                                 QOS_PROGRAM)
        self.create_subscription(JointTrajectory, 'feedforward', self.on_feedforward,
                                 QOS_PROGRAM)
        self.create_subscription(JointState, 'compensation', self.on_compensation, QOS_CONTROL)
        self.create_subscription(JointState, 'joint_states', self.on_state, QOS_CONTROL)
        self.create_timer(1.0, lambda: self.publish_diagnostics(
            values={'ticks': self.ticks, 'torque': float(self.servo.torque)}))

    def _check_points(self, msg: JointTrajectory, n: int) -> str | None:
        if len(msg.points) < 2:
            return 'fewer than two points'
        for p in msg.points:
            if len(p.positions) != n or len(p.velocities) != n:
                return f'a point has {len(p.positions)} positions / {len(p.velocities)} ' \
                       f'velocities, expected {n}'
        return None

    def _accept(self, what: str, msg: JointTrajectory, column: int, n: int):
        """Return the window of ``column`` or None (the message is then rejected and counted)."""
        why = self._check_points(msg, n)
        if why is None:
            try:
                return _window(msg, column)
            except ValueError as exc:
                why = str(exc)
        self.reject(f'{what}: {why}')
        return None

    def on_program(self, msg: JointTrajectory) -> None:
        """Keep the function generator's newest window."""
        if list(msg.joint_names) != [self.joint]:
            return self.reject(f'program for {list(msg.joint_names)}, not [{self.joint}]')
        self.program = self._accept('program', msg, 0, 1) or self.program

    def on_feedforward(self, msg: JointTrajectory) -> None:
        """Keep the load feedforward's newest window (this drive's column)."""
        names = list(msg.joint_names)
        if self.joint not in names:
            return self.reject(f'feedforward without {self.joint}')
        self.feedforward = self._accept('feedforward', msg, names.index(self.joint),
                                        len(names)) or self.feedforward

    def on_compensation(self, msg: JointState) -> None:
        """Keep the newest compensating moment of this drive (and, synced, by its tick)."""
        names = list(msg.name)
        if len(msg.effort) != len(names) or self.joint not in names:
            return self.reject('compensation: names and efforts do not match this drive')
        v = msg.effort[names.index(self.joint)]
        if not math.isfinite(v):
            return self.reject('compensation: NaN or inf')
        self.dM = v
        if self._synced():
            ns = stamp_ns(msg.header.stamp)
            self.dM_at[ns] = v
            waiting = self.waiting.pop(ns, None)
            if waiting is not None:
                self.on_state(waiting)

    def _synced(self) -> bool:
        return self.p['sync_compensation'] and self.p['use_compensation']

    def on_state(self, msg: JointState) -> None:
        """One control tick: compute and publish the torque for the measured state.

        This runs once per tick in each of the 8 servos, so it is kept to plain floats
        (ProgramWindow.value, the servo's scalar law) and one reused output message.
        """
        names = msg.name
        n = len(names)
        if self.joint not in names or len(msg.position) != n or len(msg.velocity) != n:
            return self.reject('joint_states: names, positions and velocities do not match')
        i = names.index(self.joint)
        phi, dphi = msg.position[i], msg.velocity[i]
        if not (math.isfinite(phi) and math.isfinite(dphi)):
            return self.reject('joint_states: NaN or inf')
        stamp = msg.header.stamp
        t = stamp.sec + stamp.nanosec * 1e-9
        if t == self.t_prev and self.last is not None:
            self.cmd.publish(self.last)      # a repeated tick: answer again, do not step
            return
        dt = self.p['control_period'] if self.t_prev is None or t <= self.t_prev \
            else t - self.t_prev
        if self.program is None or not self.program.covers(t):
            self.counters['program_missing'] += 1
            return
        dM = self.dM if self.p['use_compensation'] else 0.0
        if self._synced():
            ns = stamp_ns(stamp)
            if ns not in self.dM_at:
                self.waiting = {ns: msg}            # answered when its dM arrives
                return
            dM = self.dM_at[ns]
            for k in [k for k in self.dM_at if k < ns]:
                del self.dM_at[k]
        u = self.program.value(t)
        if self.p['use_feedforward']:
            if self.feedforward is None or not self.feedforward.covers(t):
                self.counters['feedforward_missing'] += 1   # no answer: a lock-step plant
                return                                      # repeats the tick
            u += self.feedforward.value(t)
        tau = self.servo.step(dt, u, phi, dphi, dM)
        self.t_prev = t
        self.ticks += 1
        out = self._out
        out.effort = array('d', (tau,))
        out.header.stamp = stamp
        self.last = out
        self.cmd.publish(out)


def main(args=None) -> int:
    """Run the joint_servo node."""
    return run_node(JointServo, args, __doc__, PARAMS)


if __name__ == '__main__':
    raise SystemExit(main())
