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
the common clock (sim time when ``use_sim_time`` is true): independent, yet synchronized by the
shared clock and the common gait start ``t0``.  To keep the per-tick message count of the graph
low, it publishes the program for a window ahead of the clock (trajectory_msgs/JointTrajectory
with positions, velocities and accelerations), every ``publish_period``; the servo interpolates.

Topic: ``program/<joint>`` (trajectory_msgs/JointTrajectory, QOS_PROGRAM).
Run: ``ros2 run biped_control function_generator --ros-args -p joint:=l_knee
-p synergy_file:=out/synergy/level/synergy.npz``.
"""

from __future__ import annotations

from builtin_interfaces.msg import Duration
import numpy as np
from rclpy.time import Time
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from ..model import COORDS
from ..synergy import Synergy
from .common import BipedNode, ParameterSpec, QOS_PROGRAM, run_node

PARAMS = (
    ParameterSpec('synergy_file', '', 'synergy.npz written by synthesize_gait', read_only=True),
    ParameterSpec('joint', 'l_knee', 'the joint whose program this generator produces',
                  read_only=True, choices=COORDS),
    ParameterSpec('t0', 0.0, 'clock time (s) of the first left heel strike: the gait start',
                  lo=0.0, hi=1e9),
    ParameterSpec('window', 0.2, 'length (s) of the program published ahead of the clock',
                  lo=0.005, hi=10.0),
    ParameterSpec('points', 41, 'points per published window', lo=2, hi=10000),
    ParameterSpec('publish_period', 0.05, 'clock time (s) between two published windows',
                  lo=0.001, hi=10.0),
)


def grid_start(now_ns: int, period: float) -> float:
    """Return the last multiple of ``period`` (s) at or before ``now_ns`` (ns), in s."""
    p = int(round(period * 1e9))
    return (now_ns // p) * p * 1e-9


def _duration(seconds: float) -> Duration:
    s = int(np.floor(seconds))
    return Duration(sec=s, nanosec=int(round((seconds - s) * 1e9)))


class FunctionGenerator(BipedNode):
    """Publish one joint's program phi_j, phi_j', phi_j'' for a window ahead of the clock."""

    def __init__(self, **kwargs):
        """Declare the parameters, load the synergy, start the publishing timer."""
        super().__init__('function_generator', PARAMS, **kwargs)
        if self.p['window'] < 2 * self.p['publish_period']:
            raise ValueError('parameter window must be >= 2 publish_period (the program would '
                             'have gaps)')
        path = self.p['synergy_file']
        if not path:
            raise ValueError('parameter synergy_file is required')
        self.synergy = Synergy.load(path)
        self.index = COORDS.index(self.p['joint'])
        topic = f"program/{self.p['joint']}"
        self.pub = self.create_publisher(JointTrajectory, topic, QOS_PROGRAM)
        self.published = 0
        self.create_timer(self.p['publish_period'], self.publish_window)
        self.create_timer(1.0, self._diagnostics)
        self.publish_window()      # at once: a lock-step plant waits for the first program
        self.get_logger().info(f"{self.p['joint']}: {self.synergy.meta['gait']} S = "
                               f"{self.synergy.meta['S']:g}, T = {self.synergy.period:g} s "
                               f'-> {self.pub.topic_name}')

    def window_at(self, now: float) -> JointTrajectory:
        """Return the program over [now, now + window] as a JointTrajectory."""
        n = self.p['points']
        rel = np.linspace(0.0, self.p['window'], n)
        tg = now + rel - self.p['t0']
        tg = np.maximum(tg, 0.0)          # before the gait starts: hold its first pose
        j = self.index
        q = self.synergy.evaluate(tg, 0, j)
        dq = self.synergy.evaluate(tg, 1, j) * (now + rel - self.p['t0'] >= 0)
        ddq = self.synergy.evaluate(tg, 2, j) * (now + rel - self.p['t0'] >= 0)
        msg = JointTrajectory()
        msg.header.stamp = Time(nanoseconds=int(round(now * 1e9))).to_msg()
        msg.header.frame_id = ''
        msg.joint_names = [self.p['joint']]
        msg.points = [JointTrajectoryPoint(positions=[float(q[k])], velocities=[float(dq[k])],
                                           accelerations=[float(ddq[k])],
                                           time_from_start=_duration(float(rel[k])))
                      for k in range(n)]
        return msg

    def publish_window(self) -> None:
        """Publish the window that starts on the publish grid at or before the clock time.

        Windows start on multiples of ``publish_period`` and their points lie on a fixed grid,
        so a servo interpolates between the same knots whichever window it holds: the graph's
        result does not depend on when a timer fires (lock-step runs repeat exactly).
        """
        msg = self.window_at(grid_start(self.get_clock().now().nanoseconds,
                                        self.p['publish_period']))
        self.pub.publish(msg)
        self.published += 1

    def _diagnostics(self) -> None:
        self.publish_diagnostics(values={'joint': self.p['joint'], 'windows': self.published})


def main(args=None) -> int:
    """Run the function_generator node."""
    return run_node(FunctionGenerator, args, __doc__, PARAMS)


if __name__ == '__main__':
    raise SystemExit(main())
