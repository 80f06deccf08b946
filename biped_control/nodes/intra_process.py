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

"""In-process delivery of the per-tick topics between the nodes of one process (composed mode).

rclcpp's composed nodes pass messages within their process without the middleware
(``use_intra_process_comms``); rclpy has no such path, so every message between two nodes of
one process is serialized, handed to DDS, taken and rebuilt as a Python object: about 30 us to
publish and as much again per subscriber, seven times per control tick in the graph of
Fig. 18 (docs/benchmarks.md, "The node graph: real-time factor in lock-step").
:class:`IntraProcess` is that path for rclpy: launch_graph's composed mode turns it on for
the process (:func:`enable`) before it makes the nodes, and every
:class:`~biped_control.nodes.common.BipedNode` then

* subscribes to a served topic in the process only (no DDS reader), and
* publishes on it through an :class:`IntraPublisher`: to the subscribers in the process, by
  a FIFO that runs their callbacks before ``publish`` returns (a callback that publishes
  queues its message behind the others, so the order is that of a single-threaded executor
  and nothing recurses), and over DDS as well whenever the topic has a subscriber outside
  the process (the recorder, ``ros2 topic echo``, a node in another process).

The subscribers of a served topic share the published object: a callback reads it and does
not keep it past its return (the nodes keep what they extracted), and a publisher may reuse
its message for the next tick (the plant does).  Only volatile, reliable per-tick topics are
served (:data:`TOPICS`): not ``/joint_commands``, the answer of each tick, which goes over DDS
so that every tick returns to the executor once (timers, services, parameter events and
messages from outside get their turn); not the programs (transient local, for late joiners).
A publisher outside the process on a served topic is not heard by the nodes in it: turn the
path off (graph file ``intra_process: false``) to inject such messages into a composed graph.
"""

from __future__ import annotations

from collections import deque
from typing import Callable, Iterable

#: The topics served in the process by default: the plant's sensors of each tick and the
#: feedback blocks' outputs (each read by nodes of the same composed process).
TOPICS = ('/joint_states', '/foot_forces', '/imu', '/base_pose', '/transducer_feedback',
          '/compensation', '/stability_margin')

_HUBS: dict = {}


class IntraProcess:
    """The in-process subscribers of the served topics and the FIFO that delivers to them."""

    def __init__(self, topics: Iterable[str] = TOPICS):
        """Serve ``topics`` (fully qualified names)."""
        self.topics = frozenset(topics)
        self._subs: dict = {}          # topic -> [callback]
        self._types: dict = {}         # topic -> message type
        self._queue: deque = deque()
        self._draining = False
        self.delivered = 0             #: callbacks run from the FIFO

    def serves(self, topic: str) -> bool:
        """Return whether ``topic`` (fully qualified) goes through this process's FIFO."""
        return topic in self.topics

    def _check_type(self, topic: str, msg_type) -> None:
        known = self._types.setdefault(topic, msg_type)
        if known is not msg_type:
            raise TypeError(f'{topic}: {msg_type.__name__} in this process, where it carries '
                            f'{known.__name__}')

    def subscribe(self, topic: str, msg_type, callback: Callable) -> 'IntraSubscription':
        """Run ``callback(msg)`` for every message published on ``topic`` in the process."""
        self._check_type(topic, msg_type)
        self._subs.setdefault(topic, []).append(callback)
        return IntraSubscription(self, topic, msg_type, callback)

    def unsubscribe(self, topic: str, callback: Callable) -> None:
        """Stop running ``callback`` for ``topic`` (a destroyed subscription or node)."""
        subs = self._subs.get(topic, [])
        if callback in subs:
            subs.remove(callback)

    def subscribers(self, topic: str) -> int:
        """Return the number of in-process subscribers of ``topic``."""
        return len(self._subs.get(topic, ()))

    def publisher(self, real, msg_type) -> 'IntraPublisher':
        """Return ``real`` (an rclpy Publisher of a served topic) wrapped for the FIFO."""
        self._check_type(real.topic_name, msg_type)
        return IntraPublisher(self, real)

    def deliver(self, topic: str, msg) -> None:
        """Queue ``msg`` for the subscribers of ``topic``; run the queue unless it runs."""
        subs = self._subs.get(topic)
        if not subs:
            return
        q = self._queue
        for cb in subs:
            q.append((cb, msg))
        if self._draining:
            return                 # a callback published: its message waits its turn
        self._draining = True
        try:
            while q:
                cb, m = q.popleft()
                self.delivered += 1
                cb(m)
        finally:
            self._draining = False
            q.clear()              # an exception escaped a callback: drop the rest


class IntraSubscription:
    """A subscription to a served topic: its name and type, and :meth:`destroy`."""

    def __init__(self, hub: IntraProcess, topic: str, msg_type, callback: Callable):
        """Hold what :meth:`IntraProcess.subscribe` registered."""
        self.topic_name, self.msg_type = topic, msg_type
        self._hub, self._callback = hub, callback

    def destroy(self) -> None:
        """Unsubscribe (idempotent)."""
        self._hub.unsubscribe(self.topic_name, self._callback)


class IntraPublisher:
    """An rclpy Publisher of a served topic: in-process subscribers by the FIFO, others by DDS.

    ``get_subscription_count`` counts both (what the plant waits for before its first tick);
    every other attribute is the rclpy Publisher's.
    """

    def __init__(self, hub: IntraProcess, real):
        """Wrap ``real`` for ``hub``."""
        self._hub, self._real, self._topic = hub, real, real.topic_name

    def publish(self, msg) -> None:
        """Publish over DDS if anyone outside the process listens, then in the process."""
        if self._real.get_subscription_count():
            self._real.publish(msg)
        self._hub.deliver(self._topic, msg)

    def get_subscription_count(self) -> int:
        """Return the subscribers outside the process (DDS) plus those in it."""
        return self._real.get_subscription_count() + self._hub.subscribers(self._topic)

    def __getattr__(self, name):
        return getattr(self._real, name)


def enable(context, topics: Iterable[str] = TOPICS) -> IntraProcess:
    """Serve ``topics`` in-process for the nodes made from now on in ``context``."""
    hub = IntraProcess(topics)
    _HUBS[id(context)] = hub
    return hub


def disable(context) -> None:
    """Stop serving in ``context`` (nodes made before keep the hub they have)."""
    _HUBS.pop(id(context), None)


def hub_for(context) -> IntraProcess | None:
    """Return the in-process hub of ``context``, or None (no composed process)."""
    return _HUBS.get(id(context))
