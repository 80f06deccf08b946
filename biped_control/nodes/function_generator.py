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

"""function_generator: one joint's program phi_j(t) of Fig. 18, published ahead of time.

"Electronic function generators deliver a set of signals {phi_j(t)} which represent the
correspondent joint position ... independently generated but properly timed and synchronized."
Each instance evaluates its own column of the synergy's Fourier series (Synergy.evaluate) on
the common clock, the plant's sim time on ``/clock``: independent, yet synchronized by the
shared clock and the common gait start ``t0``.  To keep the per-tick message count of the graph
low, it publishes the program for a window ahead of the clock (trajectory_msgs/JointTrajectory
with positions, velocities and accelerations) whenever the clock enters a new slot of
``publish_period`` (:class:`ProgramClock`); the servo interpolates.

Topics: subscribes ``/clock`` (rosgraph_msgs/Clock) and ``gait_command``
(geometry_msgs/Vector3Stamped: x = S, y = T); publishes ``program/<joint>``
(trajectory_msgs/JointTrajectory, QOS_PROGRAM).
Run: ``ros2 run biped_control function_generator --ros-args -p joint:=l_knee
-p synergy_file:=out/synergy/level_flat/synergy.npz``.
"""

from __future__ import annotations

import math

from builtin_interfaces.msg import Duration
from geometry_msgs.msg import Vector3Stamped
import numpy as np
from rclpy.time import Time
from rosgraph_msgs.msg import Clock as ClockMsg
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from ..model import COORDS
from ..schedule import GaitSchedule
from .common import (BipedNode, load_synergy, ParameterSpec, QOS_CONTROL, QOS_PROGRAM,
                     run_node, valid_stamp_ns)

#: The parameters of every node that publishes a program ahead of the clock.
PROGRAM_PARAMS = (
    ParameterSpec('synergy_file', '', 'synergy.npz written by synthesize_gait', read_only=True),
    ParameterSpec('t0', 0.0, 'clock time (s) of the first left heel strike: the gait start',
                  lo=0.0, hi=1e9, read_only=True),
    ParameterSpec('synergy_library', '', 'comma-separated synergy files of other (S, T) that '
                  'gait_command may select', read_only=True),
    ParameterSpec('window', 0.2, 'length (s) of the program published ahead of the clock',
                  lo=0.005, hi=10.0),
    ParameterSpec('points', 41, 'points per published window (every 5 ms by default)',
                  lo=2, hi=10000),
    ParameterSpec('publish_period', 0.1, 'clock time (s) between two published windows',
                  lo=0.001, hi=10.0),
)
PARAMS = PROGRAM_PARAMS + (
    ParameterSpec('joint', '', 'the joint whose program this generator produces (required)',
                  read_only=True, choices=COORDS),
)


def window_rule(p: dict) -> str | None:
    """Return why window < 2 publish_period (a program publisher's cross-parameter rule)."""
    if p['window'] < 2 * p['publish_period']:
        return (f"window must be >= 2 publish_period (the program would have gaps): window = "
                f"{p['window']:g}, publish_period = {p['publish_period']:g}")
    return None


def grid_start(now_ns: int, period: float) -> float:
    """Return the last multiple of ``period`` (s) at or before ``now_ns`` (ns), in s."""
    p = int(round(period * 1e9))
    return (now_ns // p) * p * 1e-9


def make_schedule(node) -> tuple:
    """Return (GaitSchedule of the node's synergy from t0, the synergy library)."""
    paths = [p.strip() for p in node.p['synergy_library'].split(',') if p.strip()]
    return GaitSchedule(node.synergy, node.p['t0']), [load_synergy(p) for p in paths]


def now_ns(node) -> int | None:
    """Return a gait follower's newest clock time (ns): its /clock, or its newest tick."""
    pc = getattr(node, 'program_clock', None)
    if pc is not None:
        return pc.now_ns if pc.slot is not None else None
    return getattr(node, 'newest_ns', None)


def switch_to(node, msg: Vector3Stamped) -> None:
    """Handle a gait_command on ``node`` (it has .schedule, .library): S, T at a step."""
    S, T = msg.vector.x, msg.vector.y
    if not (math.isfinite(S) and math.isfinite(T)):
        return node.reject('gait_command: NaN or inf')
    ns = valid_stamp_ns(msg.header.stamp)
    if ns is None:
        return node.reject('gait_command: stamp before 0 or nanosec >= 1e9')
    now = now_ns(node)
    if now is not None and ns < now:
        # switching at a step boundary already past would skip the blend (and, with other
        # followers not yet at that time, switch them at other boundaries)
        return node.reject(f'gait_command: stamped t = {ns / 1e9:.3f} s, before the clock '
                           f'{now / 1e9:.3f} s (send it ahead of its time)')
    match = [s for s in node.library + [node.synergy]
             if abs(s.meta['S'] - S) < 1e-6 and abs(s.meta['T'] - T) < 1e-6]
    if not match:
        have = ', '.join(f"(S={s.meta['S']:g}, T={s.meta['T']:g})"
                         for s in node.library + [node.synergy])
        return node.reject(f'gait_command: no synergy for S={S:g}, T={T:g} (have {have})')
    t_cmd = ns / 1e9
    node.switch_time = node.schedule.request(t_cmd, match[0])
    node.get_logger().info(f'S = {S:g}, T = {T:g} from t = {node.switch_time:.3f} s')
    if hasattr(node, 'publish_window'):
        node.publish_window()       # the servos get the new program before the boundary


def dominant(schedule: GaitSchedule, t: float) -> tuple:
    """Return (synergy, gait time) of the larger share of the program at clock time ``t``.

    For the blocks that hold per-synergy nominal values (the transducer block's nominal
    forces, the compensator's A(t) and B): during the half-period blend after a switch they
    use the old synergy's values until the new one's weight passes one half.
    """
    syn, tau, _ = max(schedule.parts(t), key=lambda part: part[2])
    return syn, tau


class ProgramClock:
    """Drive a program publisher from ``/clock``: a new window whenever a grid slot begins.

    The windows are published from the /clock messages themselves, not from a timer on sim
    time: in lock-step the plant waits for the servos and the servos for the windows, so a
    window must depend on nothing but the clock message that makes it due (rclpy 7.1's
    EventsExecutor can miss a sim-time timer, which deadlocked the graph).  The owner has
    ``p['publish_period']`` and ``publish_window(now_ns)``.
    """

    def __init__(self, node):
        """Subscribe ``node`` to /clock."""
        self.node, self.now_ns, self.slot = node, 0, None
        self.period_ns = int(round(node.p['publish_period'] * 1e9))
        node.create_subscription(ClockMsg, '/clock', self.on_clock, QOS_CONTROL)

    def on_clock(self, msg: ClockMsg) -> None:
        """Publish the window of a new slot (or of an earlier one, after a clock reset).

        A /clock equal to the previous one is the lock-step plant re-publishing a tick it has
        waited 0.2 s for: the current window is published again (a servo may have lost it, or
        have been handed a bad one).  A negative clock or one with nanosec >= 1e9 is rejected.
        """
        ns = valid_stamp_ns(msg.clock)
        if ns is None:
            return self.node.reject('clock: negative or nanosec >= 1e9')
        repeated = ns == self.now_ns and self.slot is not None
        self.now_ns = ns
        self.period_ns = int(round(self.node.p['publish_period'] * 1e9))
        if repeated or self.now_ns // self.period_ns != self.slot:
            self.publish()

    def publish(self) -> None:
        """Publish the window of the current slot now."""
        self.slot = self.now_ns // self.period_ns
        self.node.publish_window(self.now_ns)


def knots_ns(now: float, window: float, n: int, extra: int = 0) -> np.ndarray:
    """Return the window's knot times in integer ns: ``now`` + k h, k = -extra .. n-1+extra.

    In integers, so that one absolute knot is the same float time (ns / 1e9) in every window
    that holds it: a servo then interpolates bit-identically whichever window it has, and a
    lock-step run repeats exactly in either launch mode.
    """
    start = int(round(now * 1e9))
    h = int(round(window * 1e9 / (n - 1)))
    return start + np.arange(-extra, n + extra, dtype=np.int64) * h


def _ns_duration(ns: int) -> Duration:
    return Duration(sec=int(ns // 1_000_000_000), nanosec=int(ns % 1_000_000_000))


class FunctionGenerator(BipedNode):
    """Publish one joint's program phi_j, phi_j', phi_j'' for a window ahead of the clock."""

    rules = (window_rule,)

    def __init__(self, **kwargs):
        """Declare the parameters, load the synergy, start the publishing timer."""
        super().__init__('function_generator', PARAMS, **kwargs)
        path = self.p['synergy_file']
        if not path:
            raise ValueError('parameter synergy_file is required')
        self.synergy = load_synergy(path)
        self.schedule, self.library = make_schedule(self)
        self.index = COORDS.index(self.p['joint'])
        topic = f"program/{self.p['joint']}"
        self.pub = self.create_publisher(JointTrajectory, topic, QOS_PROGRAM)
        self.create_subscription(Vector3Stamped, 'gait_command', self.on_gait_command,
                                 QOS_CONTROL)
        self.published = 0
        self.switch_time = None
        self.program_clock = ProgramClock(self)
        self.create_timer(1.0, self._diagnostics)
        self.program_clock.publish()   # at once: a lock-step plant waits for the first program
        self.get_logger().info(f"{self.p['joint']}: {self.synergy.meta['gait']} S = "
                               f"{self.synergy.meta['S']:g}, T = {self.synergy.period:g} s "
                               f'-> {self.pub.topic_name}')

    def window_at(self, now: float) -> JointTrajectory:
        """Return the program over [now, now + window] as a JointTrajectory."""
        n = self.p['points']
        ns = knots_ns(now, self.p['window'], n)
        # the schedule holds the first pose before t0 and blends a new (S, T) in at a step
        q, dq, ddq = self.schedule.evaluate(ns / 1e9, self.index)
        msg = JointTrajectory()
        msg.header.stamp = Time(nanoseconds=int(ns[0])).to_msg()
        msg.header.frame_id = ''
        msg.joint_names = [self.p['joint']]
        msg.points = [JointTrajectoryPoint(positions=[float(q[k])], velocities=[float(dq[k])],
                                           accelerations=[float(ddq[k])],
                                           time_from_start=_ns_duration(int(ns[k] - ns[0])))
                      for k in range(n)]
        return msg

    def publish_window(self, now_ns: int | None = None) -> None:
        """Publish the window that starts on the publish grid at or before the clock time.

        Windows start on multiples of ``publish_period`` and their points lie on a fixed grid,
        so a servo interpolates between the same knots whichever window it holds: the graph's
        result does not depend on when a timer fires (lock-step runs repeat exactly).
        """
        now_ns = self.program_clock.now_ns if now_ns is None else now_ns
        msg = self.window_at(grid_start(now_ns, self.p['publish_period']))
        self.pub.publish(msg)
        self.published += 1

    def on_gait_command(self, msg: Vector3Stamped) -> None:
        """Switch to the synergy of (S, T) = (x, y) at the next step boundary after the stamp."""
        switch_to(self, msg)

    def _diagnostics(self) -> None:
        self.publish_diagnostics(values={'joint': self.p['joint'], 'windows': self.published,
                                         'switch_time': self.switch_time})


def main(args=None) -> int:
    """Run the function_generator node."""
    return run_node(FunctionGenerator, args, __doc__, PARAMS)


if __name__ == '__main__':
    raise SystemExit(main())
