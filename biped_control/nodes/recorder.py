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
object, not as the bytes off the wire: :func:`cdr_bytes` serializes it as the wire carries it.
"""

from __future__ import annotations

import importlib
from pathlib import Path
import struct

from rclpy.node import Node
from rclpy.serialization import serialize_message
from rosidl_parser.definition import (AbstractSequence, AbstractString, AbstractWString, Array,
                                      BasicType, NamespacedType)

from . import intra_process
from ..run.recording import BagWriter, RECORDED, STAMPED
from .common import QOS_RECORD

#: Bytes of the CDR primitive types (each aligned to its size, at most 8).
_PRIMITIVE = {'boolean': 1, 'octet': 1, 'char': 1, 'int8': 1, 'uint8': 1, 'int16': 2,
              'uint16': 2, 'int32': 4, 'uint32': 4, 'int64': 8, 'uint64': 8, 'float': 4,
              'double': 8, 'long double': 8, 'wchar': 2}


def _align(pos: int, n: int) -> int:
    return pos + (-pos % n)


def _fixed(t) -> bool:
    """Return whether IDL type ``t`` has the same CDR size whatever its value."""
    if isinstance(t, BasicType):
        return True
    if isinstance(t, Array):
        return _fixed(t.value_type)
    if isinstance(t, NamespacedType):
        return all(_fixed(ft) for ft in _message_class(t).SLOT_TYPES)
    return False


def _message_class(t: NamespacedType):
    return getattr(importlib.import_module('.'.join(t.namespaces)), t.name)


def _compile(t):
    """Return ``end(value, pos)``: where a field of IDL type ``t`` ends in the CDR body."""
    if isinstance(t, BasicType):
        n = _PRIMITIVE[t.typename]
        return lambda v, pos: _align(pos, n) + n
    if isinstance(t, AbstractString):
        return lambda v, pos: _align(pos, 4) + 5 + len(v.encode())
    if isinstance(t, AbstractWString):
        return lambda v, pos: _align(pos, 4) + 4 + 2 * len(v)
    vt = getattr(t, 'value_type', None)
    if isinstance(t, (AbstractSequence, Array)) and isinstance(vt, BasicType):
        n, seq = _PRIMITIVE[vt.typename], isinstance(t, AbstractSequence)

        def basic(v, pos):
            if seq:
                pos = _align(pos, 4) + 4
            return _align(pos, n) + n * len(v) if len(v) else pos
        return basic
    if isinstance(t, (AbstractSequence, Array)):
        item, seq = _compile(vt), isinstance(t, AbstractSequence)

        def items(v, pos):
            if seq:
                pos = _align(pos, 4) + 4
            for x in v:
                pos = item(x, pos)
            return pos
        return items
    if isinstance(t, NamespacedType):
        return _struct_end(_message_class(t))
    raise TypeError(f'no CDR size for {t!r}')


_STRUCTS: dict = {}


def _struct_end(cls):
    """Return ``end(msg, pos)`` of message class ``cls`` (compiled once per class)."""
    if cls in _STRUCTS:
        return _STRUCTS[cls]
    fields = list(zip(cls.get_fields_and_field_types(), cls.SLOT_TYPES))
    if all(_fixed(t) for _, t in fields):
        # a fixed layout: its end depends only on where it starts modulo 8
        ends = [None] * 8
        for r in range(8):
            pos = r
            for _, t in fields:
                pos = _compile(t)(_sample(t), pos)
            ends[r] = pos - r

        def end(msg, pos):
            return pos + ends[pos % 8]
    else:
        steps = [(name, _compile(t)) for name, t in fields]

        def end(msg, pos):
            for name, f in steps:
                pos = f(getattr(msg, name), pos)
            return pos
    _STRUCTS[cls] = end
    return end


def _sample(t):
    """Return a value of a fixed-size IDL type ``t`` (for its layout)."""
    if isinstance(t, Array):
        return [_sample(t.value_type)] * t.size
    if isinstance(t, NamespacedType):
        return _message_class(t)()
    return 0


def cdr_body_end(msg, pos: int = 0) -> int:
    """Return where ``msg`` ends in a CDR body that it starts at ``pos`` (XCDR1 alignment)."""
    return _struct_end(type(msg))(msg, pos)


def cdr_bytes(msg) -> bytes:
    """Return ``msg`` serialized as it comes off the wire (CDR, with its 4-byte header).

    rclpy's ``serialize_message`` (rmw_fastrtps) returns the estimated size of the buffer, not
    the serialized length: a message with an empty float64 sequence gets 4-12 bytes too many
    (foot_forces: 140 bytes for 132), which rosbags refuses to read.  The length here is the
    message's exact CDR length (primitives aligned to their size from the body's start;
    strings and sequences after a uint32 length), which is what DDS carries.
    """
    data = serialize_message(msg)
    return data[:4 + cdr_body_end(msg)]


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
