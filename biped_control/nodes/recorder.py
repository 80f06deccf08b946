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

"""The recorder node: every recorded topic, raw, into a rosbag2 MCAP bag (launch_graph's).

A topic served in the process (composed mode, :mod:`.intra_process`) arrives as the message
object, not as the bytes off the wire: :func:`.cdr.cdr_bytes` serializes it as the wire
carries it.
"""

from __future__ import annotations

import importlib
from pathlib import Path

from rclpy.node import Node

from . import intra_process
from .cdr import cdr_bytes, cdr_stamp_ns
from ..run.recording import BagWriter, RECORDED, STAMPED
from .common import QOS_RECORD


def make_recorder(context_kwargs: dict, bag_path: Path):
    """Return a node that writes every RECORDED topic, raw, to an MCAP bag.

    The bag time of a message is its header stamp (the plant's tick; every recorded topic is
    stamped, recording.STAMPED; a type without a header would get the newest stamp seen).
    So the recorder needs no /clock and the bag holds every tick exactly, whatever the /clock
    rate.
    """
    node = Node('recorder', **context_kwargs)
    node.bag = BagWriter(bag_path)
    node.newest_ns = 0
    node.write_errors = 0          # served topics: a message that could not be written
    hub = intra_process.hub_for(node.context)
    for topic, ty in RECORDED.items():
        def cb(data, topic=topic, stamped=ty in STAMPED):
            if stamped:
                ns = cdr_stamp_ns(data)
                if ns is not None:      # a bad stamp (before 0): the newest good one
                    node.newest_ns = ns
            node.bag.write(topic, node.newest_ns, data)
        pkg, _, name = ty.split('/')
        msg_type = getattr(importlib.import_module(f'{pkg}.msg'), name)
        name = node.resolve_topic_name(topic)
        if hub is not None and hub.serves(name):
            def from_object(msg, cb=cb):
                try:
                    cb(cdr_bytes(msg))
                except Exception:        # noqa: B902 - never into the publisher's callback
                    node.write_errors += 1
            hub.subscribe(name, msg_type, from_object)
        else:
            node.create_subscription(msg_type, topic, cb, QOS_RECORD, raw=True)
    return node
