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

"""Benchmark: the executor's price per tick of a do-nothing lock-step graph.

One 'plant' node publishes a JointState per tick; N 'servo' nodes answer each with a
JointState stamped with the tick; the plant advances when all N answers are in (the shape of
the project's graph, without its computation), composed in one process, under
SingleThreadedExecutor and under rclpy.experimental.EventsExecutor.  Usage:

    python bench/bench_executor_floor.py [--servos 6 8] [--ticks 3000]
"""

import argparse
import time

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.task import Future
from sensor_msgs.msg import JointState

from biped_control.nodes.common import QOS_CONTROL


class Plant(Node):
    """Publish a tick; advance when every servo answered it."""

    def __init__(self, n, ticks):
        """Subscribe the answers of ``n`` servos; stop after ``ticks``."""
        super().__init__('plant')
        self.n, self.ticks, self.tick, self.got = n, ticks, 0, 0
        self.pub = self.create_publisher(JointState, 'state', QOS_CONTROL)
        self.create_subscription(JointState, 'cmd', self.on_cmd, QOS_CONTROL)
        self.done = Future()

    def step(self):
        """Publish the current tick."""
        m = JointState(name=['j'], position=[0.0])
        m.header.stamp.sec = self.tick
        self.pub.publish(m)

    def on_cmd(self, m):
        """Count the answers of this tick."""
        if m.header.stamp.sec != self.tick:
            return
        self.got += 1
        if self.got == self.n:
            self.got, self.tick = 0, self.tick + 1
            if self.tick >= self.ticks:
                self.done.set_result(True)
            else:
                self.step()


class Servo(Node):
    """Answer each tick."""

    def __init__(self, i):
        """Create servo ``i``."""
        super().__init__(f'servo{i}')
        self.pub = self.create_publisher(JointState, 'cmd', QOS_CONTROL)
        self.create_subscription(JointState, 'state', self.on_state, QOS_CONTROL)

    def on_state(self, m):
        """Answer with the tick's stamp."""
        out = JointState(name=['j'], effort=[0.0])
        out.header.stamp = m.header.stamp
        self.pub.publish(out)


def measure(executor_cls, n, ticks):
    """Return ticks per second of the graph under ``executor_cls``."""
    rclpy.init()
    try:
        plant = Plant(n, ticks)
        nodes = [plant] + [Servo(i) for i in range(n)]
        ex = executor_cls()
        for nd in nodes:
            ex.add_node(nd)
        ex.spin_until_future_complete(Future(), timeout_sec=1.0)   # discovery
        t0 = time.perf_counter()
        plant.step()
        ex.spin_until_future_complete(plant.done, timeout_sec=120.0)
        return plant.tick / (time.perf_counter() - t0)
    finally:
        rclpy.try_shutdown()


def main(argv=None):
    """Print a Markdown table of ticks per second."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--servos', type=int, nargs='+', default=[6, 8])
    ap.add_argument('--ticks', type=int, default=3000)
    a = ap.parse_args(argv)
    print('| servos | SingleThreadedExecutor | EventsExecutor |\n|---|---|---|')
    for n in a.servos:
        s = measure(SingleThreadedExecutor, n, a.ticks)
        e = measure(EventsExecutor, n, a.ticks)
        print(f'| {n} | {s:.0f} ticks/s | {e:.0f} ticks/s |', flush=True)


if __name__ == '__main__':
    main()
