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

"""What every biped_control node shares: QoS, declared parameters, diagnostics, main()."""

from __future__ import annotations

import math
import sys
from typing import Any, Callable, Sequence

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
import rclpy
from rclpy._rclpy_pybind11 import RCLError
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.task import Future

#: The control path (commands, states, feedback): reliable, so that lock-step loses nothing.
#: Lock-step keeps at most a tick in flight on it; the depth of 100 (0.2 s at 500 Hz) is for
#: the observers (the recorder in the launcher's process) that may fall behind for a while:
#: a reliable writer drops what leaves its history before every reader acknowledged it.
QOS_CONTROL = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                         history=HistoryPolicy.KEEP_LAST, durability=DurabilityPolicy.VOLATILE)
#: The recorder's subscriptions: as QOS_CONTROL with a deep queue, so that it loses no tick.
QOS_RECORD = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                        history=HistoryPolicy.KEEP_LAST, durability=DurabilityPolicy.VOLATILE)
#: Programs published ahead of time (function generators, load feedforward): the newest chunk
#: is kept for late joiners.
QOS_PROGRAM = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         history=HistoryPolicy.KEEP_LAST,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)


def stamp_ns(stamp) -> int:
    """Return a builtin_interfaces/Time (a header stamp) in integer nanoseconds."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


class ParameterSpec:
    """A parameter to declare: default, description, range, read-only flag."""

    def __init__(self, name: str, default: Any, description: str, *,
                 lo: float | None = None, hi: float | None = None, read_only: bool = False,
                 choices: Sequence[str] | None = None):
        """Describe one parameter; ``choices`` restricts a string parameter."""
        self.name, self.default, self.description = name, default, description
        self.lo, self.hi, self.read_only, self.choices = lo, hi, read_only, choices

    def descriptor(self) -> ParameterDescriptor:
        """Return the ROS parameter descriptor: its range, read-only flag and description."""
        d = ParameterDescriptor(description=self.description, read_only=self.read_only)
        if self.choices:
            d.additional_constraints = 'one of: ' + ', '.join(self.choices)
        if self.lo is not None and self.hi is not None and not isinstance(self.default, bool):
            if isinstance(self.default, int):
                d.integer_range = [IntegerRange(from_value=int(self.lo), to_value=int(self.hi),
                                                step=0)]
            elif isinstance(self.default, float):
                d.floating_point_range = [FloatingPointRange(from_value=float(self.lo),
                                                             to_value=float(self.hi), step=0.0)]
        return d

    def check(self, value: Any) -> str | None:
        """Return why ``value`` is invalid, or None."""
        if isinstance(value, float) and not math.isfinite(value):
            return f'{self.name} must be finite, got {value}'
        if self.choices and value not in self.choices:
            return f'{self.name} must be one of {", ".join(self.choices)}, got {value!r}'
        if self.lo is not None and value < self.lo:
            return f'{self.name} must be >= {self.lo}, got {value}'
        if self.hi is not None and value > self.hi:
            return f'{self.name} must be <= {self.hi}, got {value}'
        return None


class BipedNode(Node):
    """A node with declared, validated parameters and a diagnostics publisher."""

    def __init__(self, name: str, specs: Sequence[ParameterSpec], **kwargs):
        """Declare every parameter of ``specs``; raise ValueError naming a bad one."""
        super().__init__(name, **kwargs)
        self._specs = {s.name: s for s in specs}
        self.p = {}
        for s in specs:
            value = self.declare_parameter(s.name, s.default, s.descriptor()).value
            why = s.check(value)
            if why:
                raise ValueError(f'parameter {why}')
            self.p[s.name] = value
        self.add_on_set_parameters_callback(self._on_set)
        self.counters = {'rejected_messages': 0}
        self.last_rejection = ''
        self._diag = self.create_publisher(DiagnosticArray, '/diagnostics', QOS_CONTROL)

    def _on_set(self, params) -> SetParametersResult:
        for prm in params:
            s = self._specs.get(prm.name)
            if s is None:
                continue
            why = s.check(prm.value)
            if why:
                self.get_logger().warning(f'rejected parameter change: {why}')
                return SetParametersResult(successful=False, reason=why)
        for prm in params:
            if prm.name in self._specs:
                self.p[prm.name] = prm.value
        return SetParametersResult(successful=True)

    def reject(self, what: str) -> None:
        """Count and log (throttled) a rejected message; the node keeps its last good data."""
        self.counters['rejected_messages'] += 1
        self.last_rejection = what
        self.get_logger().warning(f'rejected message: {what}', throttle_duration_sec=1.0)

    def publish_diagnostics(self, level: int = DiagnosticStatus.OK, message: str = 'ok',
                            values: dict | None = None) -> None:
        """Publish one DiagnosticStatus for this node with its counters and ``values``."""
        if self.counters['rejected_messages'] and level == DiagnosticStatus.OK:
            level, message = DiagnosticStatus.WARN, f'rejected messages: {self.last_rejection}'
        kv = {**self.counters, **(values or {})}
        st = DiagnosticStatus(level=level, name=self.get_fully_qualified_name(),
                              message=message, hardware_id='biped_control',
                              values=[KeyValue(key=k, value=str(v)) for k, v in kv.items()])
        arr = DiagnosticArray(status=[st])
        arr.header.stamp = self.get_clock().now().to_msg()
        self._diag.publish(arr)


def make_executor(context=None):
    """Return the executor every biped_control process spins: rclpy's EventsExecutor.

    It dispatches a callback about ten times cheaper than SingleThreadedExecutor on this
    machine (bench/bench_executor_floor.py, docs/benchmarks.md): the lock-step graph pays
    some twenty callbacks per control tick.  SingleThreadedExecutor where it is missing.
    """
    try:
        from rclpy.experimental import EventsExecutor
    except ImportError:                                  # pragma: no cover - older rclpy
        return SingleThreadedExecutor(context=context)
    return EventsExecutor(context=context)


def spin_until(executor, future=None, slice_s: float = 0.5) -> None:
    """Spin ``executor`` until ``future`` is done (None: until the context shuts down).

    Always in slices with a timeout: rclpy 7.1's EventsExecutor busy-waits (a full core) in
    ``spin()`` and in ``spin_until_future_complete`` without a timeout, and may miss a future
    completed by one of its own callbacks; with a timeout it sleeps while idle and handles
    SIGINT / SIGTERM (ExternalShutdownException).
    """
    target = future if future is not None else Future()
    while rclpy.ok() and not target.done():
        executor.spin_until_future_complete(target, timeout_sec=slice_s)


def usage(doc: str, specs: Sequence[ParameterSpec]) -> str:
    """Return the --help text of a node: its docstring and its parameter table."""
    lines = [doc.strip(), '', 'Parameters (--ros-args -p name:=value):']
    for s in specs:
        rng = ''
        if s.lo is not None and s.hi is not None:
            rng = f' [{s.lo}, {s.hi}]'
        if s.choices:
            rng = f' (one of {", ".join(s.choices)})'
        ro = ' read-only' if s.read_only else ''
        lines.append(f'  {s.name} = {s.default!r}{rng}{ro}: {s.description}')
    return '\n'.join(lines)


def run_node(factory: Callable[[], Node], args: Sequence[str] | None = None,
             doc: str = '', specs: Sequence[ParameterSpec] = (),
             until: Callable[[Node], Any] | None = None) -> int:
    """Init rclpy, build the node, spin until shutdown; turn errors into one clear line.

    ``-h``/``--help`` before any ``--ros-args`` prints the node's usage and returns 0.
    ``until(node)`` may return a future that ends the spin; its result, if an int, is the exit
    status (a bool: 3 if true, else 0 — the plant's "fallen").
    """
    argv = list(sys.argv[1:] if args is None else args)
    own = argv[:argv.index('--ros-args')] if '--ros-args' in argv else argv
    if '-h' in own or '--help' in own:
        print(usage(doc, specs))
        return 0
    try:
        rclpy.init(args=args)
    except RCLError as exc:     # e.g. a malformed --ros-args rule: say it, no traceback
        print(f'biped_control: error: {str(exc).split(", at ")[0]}', file=sys.stderr)
        return 2
    node = None
    try:
        node = factory()
        ex = make_executor()
        ex.add_node(node)
        future = until(node) if until is not None else None
        spin_until(ex, future)
        if future is not None and future.done():
            r = future.result()
            return (3 if r else 0) if isinstance(r, bool) else int(r or 0)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ValueError, OSError) as exc:
        name = node.get_name() if node is not None else 'biped_control'
        print(f'[{name}] error: {exc}', file=sys.stderr)
        return 2
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
