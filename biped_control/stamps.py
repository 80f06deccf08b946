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

"""Time stamps in integer nanoseconds: the one conversion every node and the recorder use.

A stamp is a builtin_interfaces Time (``sec``, ``nanosec``), as in a message header or a
``/clock`` message, or a Duration (``time_from_start``).  The graph counts sim time in integer
ns so that one tick is the same number everywhere (a float of seconds is only formed at the
edge, :func:`stamp_seconds`).  Pure Python: no rclpy, so that the recorder's reader and the
tests use the same functions on rosbags' messages.
"""

from __future__ import annotations

NS = 1_000_000_000


def stamp_ns(stamp) -> int:
    """Return a Time or Duration (``sec``, ``nanosec``) in integer nanoseconds."""
    return int(stamp.sec) * NS + int(stamp.nanosec)


def valid_stamp_ns(stamp) -> int | None:
    """Return a header stamp in ns, or None when it is before 0 or has nanosec >= 1e9.

    Every stamp the graph makes is a tick of the plant's sim time (>= 0); a negative one
    would overflow the bag's uint64 time and order before every tick.
    """
    sec, nsec = int(stamp.sec), int(stamp.nanosec)
    if sec < 0 or not 0 <= nsec < NS:
        return None
    return sec * NS + nsec


def stamp_seconds(stamp) -> float:
    """Return a Time or Duration in seconds (a float: for computing, not for keys)."""
    return stamp_ns(stamp) / 1e9


def split_ns(ns: int) -> tuple[int, int]:
    """Return (sec, nanosec) of ``ns`` >= 0 nanoseconds, for a Time or Duration message."""
    ns = int(ns)
    return ns // NS, ns % NS
