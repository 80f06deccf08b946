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

"""CDR bytes the nodes make or read themselves: message lengths, stamps, program windows.

The recorder writes the exact CDR bytes of a message object (:func:`cdr_bytes`) and takes a
bag time from the bytes' header stamp (:func:`cdr_stamp_ns`); the program windows
(trajectory_msgs/JointTrajectory) are written and read by numpy (:func:`encode`,
:func:`decode`).

Program windows.

The function generators and the load feedforward publish a window of 41 knots every 0.1 s,
and every servo reads it.  Built from rclpy's generated classes, a window of one drive cost
about 0.7 ms to make and publish and as much again to take and read (the feedforward's
eight drives: 1 ms and 0.8 ms); the windows of a 0.1 s slot come on a few /clock ticks, and
in real time those ticks overran (docs/benchmarks.md, "Real time").  Here the message is the
same standard JointTrajectory on the wire, its bytes laid out by :func:`encode` from the
knot arrays (publish with ``Publisher.publish(bytes)``) and read back by :func:`decode` from
a ``raw=True`` subscription, both with numpy fancy indexing over a layout computed once per
shape (:func:`_layout`).

The layout is the CDR (XCDR1, little endian) that every ROS 2 middleware uses for it: the
4-byte encapsulation header, then Header (stamp: int32 sec, uint32 nanosec; frame_id),
joint_names, and the points, each four float64 sequences (positions, velocities,
accelerations, effort: a uint32 length aligned to 4, the values aligned to 8 from the body's
start) and time_from_start (int32 sec, uint32 nanosec).  :func:`decode` reads a window whose
points all have the same sequence lengths (every window these nodes publish); any other
message (other lengths per point, a short or long buffer, a big-endian sender) gives None,
and the caller reads it with rclpy's deserializer.
"""

from __future__ import annotations

from functools import lru_cache
import importlib
import struct

import numpy as np
from rclpy.serialization import serialize_message
from rosidl_parser.definition import (AbstractSequence, AbstractString, AbstractWString, Array,
                                      BasicType, NamespacedType)

_HEADER = b'\x00\x01\x00\x00'          # CDR_LE, options 0


def _align(pos: int, n: int) -> int:
    return pos + (-pos % n)


#: Bytes of the CDR primitive types (each aligned to its size, at most 8).
_PRIMITIVE = {'boolean': 1, 'octet': 1, 'char': 1, 'int8': 1, 'uint8': 1, 'int16': 2,
              'uint16': 2, 'int32': 4, 'uint32': 4, 'int64': 8, 'uint64': 8, 'float': 4,
              'double': 8, 'long double': 8, 'wchar': 2}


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
        return lambda v, pos: _string_end(pos, v.encode())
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

    Written by a per-class writer (:func:`_writer`, compiled once per message class from its
    IDL field types): primitives aligned to their size from the body's start, strings and
    sequences after a uint32 length, little endian, which is what DDS carries.  It is not
    rclpy's ``serialize_message``: with the cut to the exact length that took the recorder
    about 0.2 ms of a composed tick for its six messages, and this writer half as much
    (docs/benchmarks.md, "The recorder's serializer"); and rmw_fastrtps's returns the
    estimated size of its buffer, not the serialized length, so that a message with an empty
    float64 sequence gets 4-12 bytes too many (foot_forces: 140 bytes for 132), which rosbags
    refuses to read.  The padding bytes are zeros (rclpy leaves them uninitialized).  A class
    with a field type the writer does not know (wide strings) is serialized by rclpy and cut
    to its exact length (:func:`cdr_body_end`).
    """
    w = _writer(type(msg))
    if w is None:
        return rclpy_cdr_bytes(msg)
    parts = [_HEADER]
    w(msg, parts, 0)
    return b''.join(parts)


def rclpy_cdr_bytes(msg) -> bytes:
    """Return rclpy's ``serialize_message(msg)`` cut to the exact CDR length.

    The padding is as rclpy leaves it (uninitialized): :func:`cdr_bytes`' path for a type its
    writer does not know.
    """
    return serialize_message(msg)[:4 + cdr_body_end(msg)]


#: struct format characters of the primitive types the writer knows (little endian).
_FORMAT = {'boolean': '?', 'octet': 'B', 'int8': 'b', 'uint8': 'B', 'int16': 'h',
           'uint16': 'H', 'int32': 'i', 'uint32': 'I', 'int64': 'q', 'uint64': 'Q', 'float': 'f',
           'double': 'd'}
_ZEROS = tuple(bytes(k) for k in range(8))
_U32 = struct.Struct('<I')
_WRITERS: dict = {}


def _writer(cls):
    """Return ``write(msg, parts, pos) -> pos`` for message class ``cls``, or None.

    ``write`` appends the CDR bytes of ``msg``, which starts at body offset ``pos``, to the
    list ``parts`` and returns the offset after it.  None: a field type it does not know.
    """
    if cls not in _WRITERS:
        try:
            _WRITERS[cls] = _struct_writer(cls)
        except TypeError:
            _WRITERS[cls] = None
    return _WRITERS[cls]


def _struct_writer(cls):
    """Return the writer of message class ``cls`` (raises TypeError for an unknown type)."""
    fields = list(zip(cls.get_fields_and_field_types(), cls.SLOT_TYPES))
    if all(_fixed(t) for _, t in fields):
        return _fixed_writer(cls)
    steps = tuple((name, _field_writer(t)) for name, t in fields)

    def write(msg, parts, pos):
        for name, w in steps:
            pos = w(getattr(msg, name), parts, pos)
        return pos
    return write


def _fixed_writer(cls):
    """Return the writer of a message of fixed layout: one ``struct`` per start modulo 8."""
    getters = []        # (attribute path, count or None for a scalar, primitive type name)

    def flatten(c, path):
        for name, t in zip(c.get_fields_and_field_types(), c.SLOT_TYPES):
            if isinstance(t, NamespacedType):
                flatten(_message_class(t), path + (name,))
            elif isinstance(t, Array) and isinstance(t.value_type, BasicType):
                getters.append((path + (name,), t.size, t.value_type.typename))
            elif isinstance(t, BasicType):
                getters.append((path + (name,), None, t.typename))
            else:
                raise TypeError(f'no CDR writer for {t!r}')
    flatten(cls, ())
    packs = []
    for r in range(8):
        fmt, pos = '<', r
        for _, count, typename in getters:
            n = _PRIMITIVE[typename]
            c = _FORMAT.get(typename)
            if c is None:
                raise TypeError(f'no CDR writer for {typename}')
            fmt += 'x' * (-pos % n) + (f'{count}{c}' if count else c)
            pos = _align(pos, n) + n * (count or 1)
        packs.append((struct.Struct(fmt), pos - r))

    def values(msg):
        out = []
        for path, count, _ in getters:
            v = msg
            for name in path:
                v = getattr(v, name)
            if count:
                out.extend(v.tolist() if isinstance(v, np.ndarray) else v)
            else:
                out.append(v)
        return out

    def write(msg, parts, pos):
        pack, size = packs[pos % 8]
        parts.append(pack.pack(*values(msg)))
        return pos + size
    return write


def _basic_writer(typename: str):
    c = _FORMAT.get(typename)
    if c is None:
        raise TypeError(f'no CDR writer for {typename}')
    one, n = struct.Struct('<' + c), _PRIMITIVE[typename]

    def write(v, parts, pos):
        pad = -pos % n
        parts.append(_ZEROS[pad] + one.pack(v) if pad else one.pack(v))
        return pos + pad + n
    return write, c, n


def _string_write(v, parts, pos):
    b = v.encode()
    pad = -pos % 4
    parts.append(b''.join((_ZEROS[pad], _U32.pack(len(b) + 1), b, b'\x00')))
    return pos + pad + 5 + len(b)


@lru_cache(maxsize=64)
def _strings_bytes(v: tuple, seq: bool, start: int) -> tuple[bytes, int]:
    """Return the bytes of a sequence (or array) of strings that starts at ``start`` (mod 4)."""
    parts = []
    pos = start
    if seq:
        pos = _sequence_head(parts, pos, len(v))
    for x in v:
        pos = _string_write(x, parts, pos)
    return b''.join(parts), pos - start


def _sequence_head(parts, pos: int, m: int) -> int:
    """Append the uint32 length ``m`` of a sequence (aligned to 4) at ``pos``; return the end."""
    pad = -pos % 4
    parts.append(_ZEROS[pad] + _U32.pack(m))
    return pos + pad + 4


def _strings_writer(seq: bool):
    """Return the writer of a sequence (or array) of strings: cached (joint names repeat)."""
    def write(v, parts, pos):
        b, n = _strings_bytes(tuple(v), seq, pos % 4)
        parts.append(b)
        return pos + n
    return write


def _values_bytes(v, c: str, dtype: np.dtype) -> bytes:
    """Return the little-endian bytes of a primitive sequence or array ``v``."""
    if isinstance(v, np.ndarray):
        return np.ascontiguousarray(v, dtype=dtype).tobytes()
    if isinstance(v, (bytes, bytearray)):
        return bytes(v)
    return struct.pack(f'<{len(v)}{c}', *v)


def _field_writer(t):
    """Return ``write(value, parts, pos) -> pos`` for a field of IDL type ``t``."""
    if isinstance(t, BasicType):
        return _basic_writer(t.typename)[0]
    if isinstance(t, AbstractString):
        return _string_write
    if isinstance(t, NamespacedType):
        return _struct_writer(_message_class(t))
    if not isinstance(t, (AbstractSequence, Array)):
        raise TypeError(f'no CDR writer for {t!r}')
    seq, vt = isinstance(t, AbstractSequence), t.value_type
    if isinstance(vt, BasicType):
        _, c, n = _basic_writer(vt.typename)
        dtype = np.dtype('<' + c) if c != '?' else np.dtype(bool)

        def basic(v, parts, pos):
            m = len(v)
            if seq:
                pos = _sequence_head(parts, pos, m)
            if m:
                pad = -pos % n
                if pad:
                    parts.append(_ZEROS[pad])
                parts.append(_values_bytes(v, c, dtype))
                pos += pad + n * m
            return pos
        return basic
    if isinstance(vt, AbstractString):
        return _strings_writer(seq)
    item = _field_writer(vt)

    def items(v, parts, pos):
        if seq:
            pos = _sequence_head(parts, pos, len(v))
        for x in v:
            pos = item(x, parts, pos)
        return pos
    return items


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


def _string_end(pos: int, s: bytes) -> int:
    return _align(pos, 4) + 4 + len(s) + 1


@lru_cache(maxsize=64)
def _layout(start: int, n: int, lens: tuple) -> tuple:
    """Return the byte offsets (from the body's start) of ``n`` points from ``start``.

    ``lens``: the four sequence lengths of every point.  Returns (length offsets (n, 4),
    value offsets: for each sequence an (n, len) array (None if empty), time offsets (n,),
    end).
    """
    len_off = np.empty((n, 4), dtype=np.int64)
    val_off = [np.empty((n, m), dtype=np.int64) if m else None for m in lens]
    t_off = np.empty(n, dtype=np.int64)
    pos = start
    for k in range(n):
        for f, m in enumerate(lens):
            pos = _align(pos, 4)
            len_off[k, f] = pos
            pos += 4
            if m:
                pos = _align(pos, 8)
                val_off[f][k] = pos + 8 * np.arange(m)
                pos += 8 * m
        pos = _align(pos, 4)
        t_off[k] = pos
        pos += 8
    return len_off, tuple(val_off), t_off, pos


def _head(stamp_ns: int, names: tuple, frame_id: bytes = b'') -> tuple[bytes, int]:
    """Return the bytes of header and joint_names and the body offset of the points' count."""
    sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
    parts = [struct.pack('<iII', sec, nsec, len(frame_id) + 1), frame_id, b'\x00']
    pos = _string_end(8, frame_id)
    parts.append(b'\x00' * (_align(pos, 4) - pos))
    pos = _align(pos, 4)
    parts.append(struct.pack('<I', len(names)))
    pos += 4
    for s in names:
        b = s.encode()
        parts += [struct.pack('<I', len(b) + 1), b, b'\x00']
        end = pos + 4 + len(b) + 1
        parts.append(b'\x00' * (_align(end, 4) - end))
        pos = _align(end, 4)
    return b''.join(parts), pos


def encode(stamp_ns: int, names, times_ns, positions, velocities, accelerations=None,
           effort=None) -> bytes:
    """Return the CDR bytes of a JointTrajectory: knot k at ``times_ns[k]`` after the stamp.

    ``positions``, ``velocities`` (and the optional ``accelerations``, ``effort``): arrays
    (n, len(names)) of the n knots; an omitted field is an empty sequence in every point.
    """
    names = tuple(names)
    t = np.asarray(times_ns, dtype=np.int64)
    fields = [np.asarray(a, dtype='<f8').reshape(len(t), -1) if a is not None else None
              for a in (positions, velocities, accelerations, effort)]
    lens = tuple(0 if a is None else a.shape[1] for a in fields)
    head, pos = _head(stamp_ns, names)
    len_off, val_off, t_off, end = _layout(pos + 4, len(t), lens)
    body = np.zeros(end, dtype=np.uint8)
    body[:len(head)] = np.frombuffer(head, dtype=np.uint8)
    body[pos:pos + 4] = np.frombuffer(struct.pack('<I', len(t)), dtype=np.uint8)
    _put(body, len_off, np.broadcast_to(np.asarray(lens, dtype='<u4'), len_off.shape), 4)
    for a, off in zip(fields, val_off):
        if off is not None:
            _put(body, off, a, 8)
    sec, nsec = np.divmod(t, 1_000_000_000)
    _put(body, t_off, sec.astype('<i4'), 4)
    _put(body, t_off + 4, nsec.astype('<u4'), 4)
    return _HEADER + body.tobytes()


def _put(body: np.ndarray, off: np.ndarray, values: np.ndarray, size: int) -> None:
    """Write ``values`` (little endian, ``size`` bytes each) at byte offsets ``off``."""
    raw = np.ascontiguousarray(values).view(np.uint8).reshape(-1, size)
    body[(off.reshape(-1, 1) + np.arange(size)).ravel()] = raw.ravel()


def _get(body: np.ndarray, off: np.ndarray, dtype: str) -> np.ndarray:
    """Read values of ``dtype`` at byte offsets ``off`` (any shape)."""
    size = np.dtype(dtype).itemsize
    idx = off.reshape(-1, 1) + np.arange(size)
    return body[idx.ravel()].view(dtype).reshape(off.shape)


class Window:
    """A decoded JointTrajectory: its stamp (ns), joint names and knot arrays."""

    __slots__ = ('stamp_ns', 'sec', 'nanosec', 'names', 'times_ns', 'positions',
                 'velocities', 'accelerations', 'effort', 't_sec', 't_nanosec')


def decode(data: bytes) -> Window | None:
    """Return the window in ``data`` (CDR bytes of a JointTrajectory), or None.

    None: not a little-endian CDR message of uniform points that fills ``data`` to its last
    byte (up to the 3 bytes of padding a middleware may add); read such a message with rclpy.
    """
    if len(data) < 24 or data[:2] != _HEADER[:2]:
        return None
    body = np.frombuffer(data, dtype=np.uint8, offset=4)
    try:
        sec, nsec, flen = struct.unpack_from('<iII', data, 4)
        pos = _align(8 + 4 + flen, 4)
        (count,) = struct.unpack_from('<I', data, 4 + pos)
        if count > 1000:
            return None
        pos += 4
        names = []
        for _ in range(count):
            (ln,) = struct.unpack_from('<I', data, 4 + pos)
            if ln < 1 or pos + 4 + ln > len(body):
                return None
            names.append(bytes(body[pos + 4:pos + 3 + ln]).decode())
            pos = _align(pos + 4 + ln, 4)
        (n,) = struct.unpack_from('<I', data, 4 + pos)
        pos += 4
        if n == 0 or n > 100_000:
            return None
        lens, p = [], pos               # the first point's sequence lengths
        for _ in range(4):
            p = _align(p, 4)
            (m,) = struct.unpack_from('<I', data, 4 + p)
            if m > 1000:
                return None
            lens.append(m)
            p += 4 + (_align(p + 4, 8) - (p + 4) + 8 * m if m else 0)
        lens = tuple(lens)
        len_off, val_off, t_off, end = _layout(pos, n, lens)
        if not end <= len(body) <= end + 3:
            return None
        if not np.array_equal(_get(body, len_off, '<u4'), np.broadcast_to(lens, len_off.shape)):
            return None
    except (struct.error, UnicodeDecodeError, IndexError):
        return None
    w = Window()
    w.stamp_ns, w.sec, w.nanosec, w.names = sec * 1_000_000_000 + nsec, sec, nsec, names
    w.positions, w.velocities, w.accelerations, w.effort = (
        _get(body, off, '<f8') if off is not None else np.zeros((n, 0)) for off in val_off)
    w.t_sec = _get(body, t_off, '<i4')
    w.t_nanosec = _get(body, t_off + 4, '<u4')
    w.times_ns = w.t_sec.astype(np.int64) * 1_000_000_000 + w.t_nanosec
    return w


def from_message(msg, n: int) -> Window | str:
    """Return the window of a JointTrajectory object, or why it is not one of ``n`` drives.

    The slow path, for a message that :func:`decode` does not read (or an object handed over
    in the process): every point must have ``n`` positions and ``n`` velocities.
    """
    pts = msg.points
    if not 2 <= len(pts) <= 100_000:
        return f'{len(pts)} points (2 to 100000 expected)'
    st = msg.header.stamp
    for p in pts:
        if len(p.positions) != n or len(p.velocities) != n:
            return f'a point has {len(p.positions)} positions / {len(p.velocities)} ' \
                   f'velocities, expected {n}'
    w = Window()
    w.sec, w.nanosec, w.names = st.sec, st.nanosec, list(msg.joint_names)
    w.stamp_ns = st.sec * 1_000_000_000 + st.nanosec
    w.positions = np.array([p.positions for p in pts], dtype=float).reshape(len(pts), n)
    w.velocities = np.array([p.velocities for p in pts], dtype=float).reshape(len(pts), n)
    w.accelerations = w.effort = None
    w.t_sec = np.array([p.time_from_start.sec for p in pts], dtype=np.int64)
    w.t_nanosec = np.array([p.time_from_start.nanosec for p in pts], dtype=np.int64)
    w.times_ns = w.t_sec * 1_000_000_000 + w.t_nanosec
    return w


def check(w: Window, n: int, position_limit: float, rate_limit: float) -> str | None:
    """Return why ``w`` is not a usable window of ``n`` drives, or None.

    2 to 100000 points, a stamp at or after 0 with nanosec < 1e9, n positions and velocities
    per point, every time_from_start at or after 0 with nanosec < 1e9, and every position and
    velocity finite and within the limits.
    """
    k = len(w.times_ns)
    if not 2 <= k <= 100_000:
        return f'{k} points (2 to 100000 expected)'
    if w.sec < 0 or not 0 <= w.nanosec < 1_000_000_000:
        return 'stamp before 0 or nanosec >= 1e9'
    if w.positions.shape != (k, n) or w.velocities.shape != (k, n):
        return f'a point has {w.positions.shape[1]} positions / {w.velocities.shape[1]} ' \
               f'velocities, expected {n}'
    if np.any(w.t_sec < 0) or np.any(w.t_nanosec >= 1_000_000_000):
        return 'a point has a negative time_from_start or nanosec >= 1e9'
    with np.errstate(invalid='ignore'):
        if not (np.all(np.abs(w.positions) <= position_limit)
                and np.all(np.abs(w.velocities) <= rate_limit)):
            return 'NaN, inf or implausible values (|q| > 100 rad or |dq| > 1e4 rad/s)'
    return None
