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

from geometry_msgs.msg import Vector3Stamped
from rclpy.serialization import deserialize_message
from trajectory_msgs.msg import JointTrajectory

from ..names import COORDS
from . import cdr
from .common import BipedNode, load_synergy, ParameterSpec, QOS_CONTROL, QOS_PROGRAM, run_node
from .programs import (grid_start, knots_ns, make_schedule, PROGRAM_PARAMS, ProgramClock,
                       switch_to, window_rule)

PARAMS = PROGRAM_PARAMS + (
    ParameterSpec('joint', '', 'the joint whose program this generator produces (required)',
                  read_only=True, choices=COORDS),
)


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

    def window_bytes(self, now: float) -> bytes:
        """Return the program over [now, now + window] as a JointTrajectory's CDR bytes.

        Each knot holds the position, velocity and acceleration of the drive; built with
        numpy (:mod:`.cdr`), not with rclpy's message classes.
        """
        n = self.p['points']
        ns = knots_ns(now, self.p['window'], n)
        # the schedule holds the first pose before t0 and blends a new (S, T) in at a step
        q, dq, ddq = self.schedule.evaluate(ns / 1e9, self.index)
        return cdr.encode(int(ns[0]), [self.p['joint']], ns - ns[0], q, dq, ddq)

    def window_at(self, now: float) -> JointTrajectory:
        """Return the program over [now, now + window] as a JointTrajectory."""
        return deserialize_message(self.window_bytes(now), JointTrajectory)

    def publish_window(self, now_ns: int | None = None) -> None:
        """Publish the window that starts on the publish grid at or before the clock time.

        Windows start on multiples of ``publish_period`` and their points lie on a fixed grid,
        so a servo interpolates between the same knots whichever window it holds: the graph's
        result does not depend on when a timer fires (lock-step runs repeat exactly).
        """
        now_ns = self.program_clock.due_ns if now_ns is None else now_ns
        self.pub.publish(self.window_bytes(grid_start(now_ns, self.p['publish_period'])))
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
