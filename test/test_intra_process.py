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

"""The composed process's in-process path (nodes.intra_process).

That the composed graph walks the same ticks with it as over DDS, bit for bit:
test_graph.test_two_runs_give_identical_trajectories.
"""

from __future__ import annotations

import time

import numpy as np
import pytest

from biped_control.nodes import intra_process
from biped_control.nodes.intra_process import IntraProcess


class _Pub:
    """A stand-in for an rclpy Publisher: counts DDS publishes."""

    def __init__(self, topic, outside=0):
        self.topic_name, self.outside, self.sent = topic, outside, []

    def get_subscription_count(self):
        return self.outside

    def publish(self, msg):
        self.sent.append(msg)


def test_fifo_order_without_recursion() -> None:
    """A callback that publishes queues behind the others: breadth first, not recursive."""
    hub = IntraProcess(('/a', '/b'))
    a, b = hub.publisher(_Pub('/a'), int), hub.publisher(_Pub('/b'), int)
    seen = []

    def a1(m):
        seen.append(('a1', m))
        if m < 3:
            b.publish(10 * m)

    def on_b(m):
        seen.append(('b', m))
        if m < 20:
            a.publish(m // 10 + 1)
    hub.subscribe('/a', int, a1)
    hub.subscribe('/a', int, lambda m: seen.append(('a2', m)))
    hub.subscribe('/b', int, on_b)
    a.publish(1)
    # recursive delivery would have run b(10) before a2 saw 1
    assert seen == [('a1', 1), ('a2', 1), ('b', 10), ('a1', 2), ('a2', 2), ('b', 20)]
    assert hub.delivered == 6 and not hub._draining


def test_outside_subscribers_get_dds_and_counts_add_up() -> None:
    """DDS only when someone outside listens; the count is DDS plus the process's own."""
    hub = IntraProcess(('/x',))
    inside = []
    hub.subscribe('/x', int, inside.append)
    alone, heard = _Pub('/x', outside=0), _Pub('/x', outside=2)
    p, q = hub.publisher(alone, int), hub.publisher(heard, int)
    p.publish(1)
    q.publish(2)
    assert inside == [1, 2] and alone.sent == [] and heard.sent == [2]
    assert p.get_subscription_count() == 1 and q.get_subscription_count() == 3
    assert p.topic_name == '/x'                       # the rest is the rclpy Publisher's
    assert not hub.serves('/y')


def test_a_type_mismatch_is_refused() -> None:
    """Two types on one topic in the process: a clear error, as DDS would not match them."""
    hub = IntraProcess(('/x',))
    hub.subscribe('/x', int, lambda m: None)
    with pytest.raises(TypeError, match='/x: float in this process, where it carries int'):
        hub.publisher(_Pub('/x'), float)


def test_a_failing_callback_leaves_the_fifo_usable() -> None:
    """An exception out of a callback empties the queue; the next publish delivers again."""
    hub = IntraProcess(('/x',))
    got = []

    def bad(m):
        if m == 1:
            raise RuntimeError('boom')
        got.append(m)
    hub.subscribe('/x', int, bad)
    p = hub.publisher(_Pub('/x'), int)
    with pytest.raises(RuntimeError):
        p.publish(1)
    p.publish(2)
    assert got == [2]


@pytest.mark.ros
def test_nodes_of_a_composed_process(rclpy_context) -> None:
    """Nodes made after enable(): no DDS reader, delivery in publish, DDS for outsiders."""
    from rclpy.node import Node
    from sensor_msgs.msg import JointState

    from biped_control.nodes.common import BipedNode, QOS_CONTROL
    hub = intra_process.enable(rclpy_context)
    try:
        talker = BipedNode('talker', (), context=rclpy_context)
        listener = BipedNode('listener', (), context=rclpy_context)
        got = []
        sub = listener.create_subscription(JointState, 'joint_states', got.append, QOS_CONTROL)
        pub = talker.create_publisher(JointState, 'joint_states', QOS_CONTROL)
        assert isinstance(pub, intra_process.IntraPublisher)
        assert sub.topic_name == '/joint_states' and hub.subscribers('/joint_states') == 1
        assert talker.count_subscribers('/joint_states') == 0      # no DDS reader
        msg = JointState(name=['a'], position=[1.0])
        pub.publish(msg)
        assert got == [msg] and got[0] is msg                      # before publish returned
        # a plain rclpy node (not served) subscribes over DDS: the publisher then uses DDS too
        outsider = Node('outsider', context=rclpy_context)
        heard = []
        outsider.create_subscription(JointState, 'joint_states', heard.append, QOS_CONTROL)
        from rclpy.executors import SingleThreadedExecutor
        ex = SingleThreadedExecutor(context=rclpy_context)
        ex.add_node(outsider)
        deadline = time.monotonic() + 10.0
        while pub.get_subscription_count() < 2 and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.05)
        assert pub.get_subscription_count() == 2
        pub.publish(JointState(name=['a'], position=[2.0]))
        while not heard and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.05)
        assert [list(m.position) for m in heard] == [[2.0]]
        assert [list(m.position) for m in got] == [[1.0], [2.0]]
        listener.destroy_node()                                    # unsubscribes from the hub
        assert hub.subscribers('/joint_states') == 0
        # topics not served (the answer of each tick) stay on DDS
        cmd = talker.create_publisher(JointState, 'joint_commands', QOS_CONTROL)
        assert not isinstance(cmd, intra_process.IntraPublisher)
        for n in (talker, outsider):
            n.destroy_node()
    finally:
        intra_process.disable(rclpy_context)
    assert intra_process.hub_for(rclpy_context) is None


@pytest.mark.ros
def test_the_recorder_in_a_composed_process(rclpy_context, tmp_path) -> None:
    """It writes served topics from the objects; one it cannot write is counted, not raised."""
    from sensor_msgs.msg import JointState

    from biped_control.nodes.recorder import make_recorder
    from biped_control.run.recording import read_run
    hub = intra_process.enable(rclpy_context)
    try:
        rec = make_recorder({'context': rclpy_context}, tmp_path / 'bag')
        others = []
        hub.subscribe('/joint_states', JointState, others.append)
        pub = intra_process.IntraPublisher(hub, _Pub('/joint_states'))
        for k in range(3):
            msg = JointState(name=['l_knee'], position=[0.1 * k], velocity=[0.0], effort=[0.0])
            msg.header.stamp.nanosec = 2_000_000 * k
            pub.publish(msg)
        pub.publish('not a message')
        assert rec.write_errors == 1 and len(others) == 4     # the others still got it
        rec.bag.close()
        rec.destroy_node()
    finally:
        intra_process.disable(rclpy_context)
    run = read_run(tmp_path / 'bag')
    np.testing.assert_allclose(run['t'], [0.0, 0.002, 0.004])
