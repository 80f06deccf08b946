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

"""The recorder node: every recorded topic, raw, into a rosbag2 MCAP bag (launch_graph's)."""

from __future__ import annotations

import importlib
from pathlib import Path
import struct

from rclpy.node import Node

from ..run.recording import BagWriter, RECORDED, STAMPED
from .common import QOS_RECORD


def cdr_stamp_ns(data: bytes) -> int | None:
    """Return the header stamp (ns) of a serialized message whose first field is a Header.

    None for a stamp before 0 or with nanosec >= 1e9 (a bag's time is an unsigned integer).
    """
    try:
        sec, nsec = struct.unpack_from('<iI' if data[1] == 1 else '>iI', data, 4)
    except (struct.error, IndexError):
        return None
    if sec < 0 or nsec >= 1_000_000_000:
        return None
    return sec * 1_000_000_000 + nsec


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
    for topic, ty in RECORDED.items():
        def cb(data, topic=topic, stamped=ty in STAMPED):
            if stamped:
                ns = cdr_stamp_ns(data)
                if ns is not None:      # a bad stamp (before 0): the newest good one
                    node.newest_ns = ns
            node.bag.write(topic, node.newest_ns, data)
        pkg, _, name = ty.split('/')
        msg_type = getattr(importlib.import_module(f'{pkg}.msg'), name)
        node.create_subscription(msg_type, topic, cb, QOS_RECORD, raw=True)
    return node
