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

"""What the program publishers and the gait followers share (not a node).

* the parameters of a program publisher and its /clock-driven window grid
  (:data:`PROGRAM_PARAMS`, :class:`ProgramClock`, :func:`knots_ns`);
* the stamped gait_command of S and T (:func:`switch_to`) and, during a switch's blend, the
  synergy that dominates (:func:`dominant`);
* the servo parameters that the load feedforward and the joint servos must agree on
  (:data:`SERVO_PARAMS`, :func:`servo_bank`);
* the transducer block's feedback message, which the compensator reads
  (:data:`FEEDBACK_FIELDS`, :func:`feedback_message`).
"""

from __future__ import annotations

import math

from geometry_msgs.msg import Vector3Stamped
import numpy as np
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState

from ..blocks.program import drive_servo_params
from ..blocks.schedule import GaitSchedule
from ..names import FEEDBACK_FIELDS
from ..stamps import valid_stamp_ns
from .common import load_synergy, ParameterSpec, QOS_CONTROL

#: The parameters of every node that publishes a program ahead of the clock.
PROGRAM_PARAMS = (
    ParameterSpec('synergy_file', '', 'synergy.npz written by synthesize_gait', read_only=True),
    ParameterSpec('t0', 0.0, 'clock time (s) of the first left heel strike: the gait start',
                  lo=0.0, hi=1e9, read_only=True),
    ParameterSpec('synergy_library', '', 'comma-separated synergy files of other (S, T) that '
                  'gait_command may select (an index.json: its files)', read_only=True),
    ParameterSpec('window', 0.2, 'length (s) of the program published ahead of the clock',
                  lo=0.005, hi=10.0),
    ParameterSpec('points', 41, 'points per published window (every 5 ms by default)',
                  lo=2, hi=10000),
    ParameterSpec('publish_period', 0.1, 'clock time (s) between two published windows',
                  lo=0.001, hi=10.0),
    ParameterSpec('publish_offset', 0.0, 'clock time (s) after its grid start at which a '
                  'window is published (< publish_period; launch_graph staggers the program '
                  'publishers so that their windows do not all land on one tick)', lo=0.0,
                  hi=10.0),
)


def window_rule(p: dict) -> str | None:
    """Return why window < 2 publish_period or publish_offset >= publish_period, or None.

    (A program publisher's cross-parameter rule.)  A window starting on the grid at g and
    published at g + publish_offset must cover until the next one is published, at
    g + publish_period + publish_offset: window >= 2 publish_period > that.
    """
    if p['window'] < 2 * p['publish_period']:
        return (f"window must be >= 2 publish_period (the program would have gaps): window = "
                f"{p['window']:g}, publish_period = {p['publish_period']:g}")
    if p.get('publish_offset', 0.0) >= p['publish_period']:
        return (f"publish_offset must be < publish_period: publish_offset = "
                f"{p['publish_offset']:g}, publish_period = {p['publish_period']:g}")
    return None


def grid_start(now_ns: int, period: float) -> float:
    """Return the last multiple of ``period`` (s) at or before ``now_ns`` (ns), in s."""
    p = int(round(period * 1e9))
    return (now_ns // p) * p * 1e-9


def library_files(entries: str) -> list:
    """Return the synergy files of a comma-separated ``synergy_library`` parameter.

    An entry ending in ``.json`` is a library index (``synthesize_gait --library``, the
    synergy_replanner's library): it stands for the files of its plausible points.  Raises
    ValueError naming an index that cannot be read.
    """
    out = []
    for e in (x.strip() for x in entries.split(',')):
        if not e:
            continue
        if e.endswith('.json'):
            from ..synthesis.replanning import SynergyLibrary
            try:
                lib = SynergyLibrary.from_index(e)
            except (OSError, KeyError, TypeError, ValueError) as exc:
                raise ValueError(f'synergy_library: {e}: {type(exc).__name__}: {exc}') from None
            out += [str(q.path) for q in lib.points if q.available]
        else:
            out.append(e)
    return out


def make_schedule(node) -> tuple:
    """Return (GaitSchedule of the node's synergy from t0, the synergy library).

    A library synergy of the node's own (S, T) is left out: a gait command back to it plays
    the node's synergy_file.
    """
    own = (node.synergy.meta['S'], node.synergy.meta['T'])
    lib = [load_synergy(p) for p in library_files(node.p['synergy_library'])]
    lib = [s for s in lib if abs(s.meta['S'] - own[0]) > 1e-6 or abs(s.meta['T'] - own[1]) > 1e-6]
    return GaitSchedule(node.synergy, node.p['t0']), lib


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

    @property
    def due_ns(self) -> int:
        """Return the clock time less ``publish_offset`` (at least 0): its slot is due."""
        return max(0, self.now_ns - int(round(self.node.p.get('publish_offset', 0.0) * 1e9)))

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
        if repeated or self.due_ns // self.period_ns != self.slot:
            self.publish()

    def publish(self) -> None:
        """Publish the window of the current slot now (the slot of the clock less the offset)."""
        due = self.due_ns
        self.slot = due // self.period_ns
        self.node.publish_window(due)


def knots_ns(now: float, window: float, n: int, extra: int = 0) -> np.ndarray:
    """Return the window's knot times in integer ns: ``now`` + k h, k = -extra .. n-1+extra.

    In integers, so that one absolute knot is the same float time (ns / 1e9) in every window
    that holds it: a servo then interpolates bit-identically whichever window it has, and a
    lock-step run repeats exactly in either launch mode.
    """
    start = int(round(now * 1e9))
    h = int(round(window * 1e9 / (n - 1)))
    return start + np.arange(-extra, n + extra, dtype=np.int64) * h


SERVO_PARAMS = (
    ParameterSpec('bandwidth_hz', 6.0, 'leg and trunk servo bandwidth f_n (Hz): kp = J '
                  '(2 pi f_n)^2, J the geometric mean of A[j, j] over the period', lo=0.1,
                  hi=20.0, read_only=True),
    ParameterSpec('frontal_bandwidth_hz', 1.0, 'bandwidth of the frontal (theta) drive (Hz)',
                  lo=0.1, hi=20.0, read_only=True),
    ParameterSpec('zeta', 0.8, 'servo damping ratio: kd = 2 zeta J 2 pi f_n', lo=0.1, hi=3.0,
                  read_only=True),
    ParameterSpec('tau_a', 0.03, 'pneumatic actuator lag time constant (s)', lo=0.001, hi=0.2,
                  read_only=True),
    ParameterSpec('tau_max', 0.0, 'torque saturation (N m); 0: 1.25 x the peak nominal load, '
                  'at least 150 N m', lo=0.0, hi=5000.0, read_only=True),
)


def servo_bank(node, syn):
    """Return the drives' ServoParams (8,) from a node's servo parameters."""
    p = node.p
    return drive_servo_params(syn, p['bandwidth_hz'], p['frontal_bandwidth_hz'], p['zeta'],
                              p['tau_a'], p['tau_max'] or None)


#: The transducer_feedback array's layout label (blocks.transducer.FEEDBACK_FIELDS).
FEEDBACK_LABEL = ','.join(FEEDBACK_FIELDS)


def feedback_message(values, stamp=None) -> JointState:
    """Return the transducer_feedback message: FEEDBACK_FIELDS and their values, stamped."""
    msg = JointState(name=list(FEEDBACK_FIELDS), effort=[float(v) for v in values])
    if stamp is not None:
        msg.header.stamp = stamp
    return msg
