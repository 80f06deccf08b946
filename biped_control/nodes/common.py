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
import threading
from typing import Any, Callable, Sequence

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
import numpy as np
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
import rclpy
from rclpy._rclpy_pybind11 import RCLError
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.task import Future
from sensor_msgs.msg import Imu, JointState

from . import intra_process
from ..names import COORDS
from ..names import TRANSDUCER_ORDER
from ..stamps import split_ns, stamp_ns, stamp_seconds, valid_stamp_ns  # noqa: F401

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


def stamp_msg(ns: int) -> Time:
    """Return the builtin_interfaces Time of ``ns`` >= 0 nanoseconds (a header stamp)."""
    sec, nanosec = split_ns(ns)
    return Time(sec=sec, nanosec=nanosec)


#: Largest plausible magnitude of a joint angle [rad], rate [rad/s], generic value (a torque,
#: a force, a moment, an acceleration): anything beyond is rejected as corrupt (1e308 is
#: finite but makes every computation that touches it overflow to inf, then NaN).
POSITION_LIMIT = 100.0
RATE_LIMIT = 1e4
VALUE_LIMIT = 1e7
#: How far ahead of a node's newest tick a stamped input may be filed (ns of sim time), and
#: how many stamps a store keyed by stamp keeps: a flood of future stamps cannot grow it.
STORE_HORIZON_NS = 1_000_000_000
STORE_MAX = 1000


def bounded(values, limit: float) -> bool:
    """Return whether every value is finite and within +-``limit`` (NaN fails)."""
    for v in values:
        if not -limit <= v <= limit:
            return False
    return True


def file_by_stamp(store: dict, ns: int, value, newest_ns: int | None) -> bool:
    """File ``value`` under ``ns`` in ``store``; False (not filed) when ``ns`` is too far ahead.

    Too far ahead: more than STORE_HORIZON_NS after ``newest_ns`` (the node's newest tick;
    None before the first: no horizon).  Beyond STORE_MAX stamps the oldest goes.
    """
    if newest_ns is not None and ns > newest_ns + STORE_HORIZON_NS:
        return False
    store[ns] = value
    while len(store) > STORE_MAX:
        del store[min(store)]
    return True


def _same(a, b) -> bool:
    if isinstance(a, tuple):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    return bool(np.array_equal(a, b))


class TickJoin:
    """Lock-step's join: the stamped inputs of each tick, and the ticks that wait for them.

    A node that answers tick k only with the inputs stamped k (the servo's dM, the transducer
    block's pad forces, the compensator's IMU and feedback) files each input under its stamp
    (:meth:`file`), parks every tick it is to answer (:meth:`wait`) and answers the ticks
    :meth:`ready` returns, oldest first, taking their inputs (:meth:`take`).  Ticks are
    answered in order: a tick whose inputs are in waits behind an older one whose inputs are
    not, so that two ticks in flight (the plant's ``pipeline``: it publishes tick k+1 before
    it has the commands of tick k) are answered k, then k+1, whatever order the inputs of
    the two ticks arrive in (topics of one publisher are not ordered with each other).  At
    most ``depth`` ticks wait; a newer one abandons the oldest (``counters['abandoned_ticks']``:
    its inputs never came, as when a real-time plant has moved on).  A second, different
    value for a stamp counts in ``counters[conflict_counter]`` (the first is kept); one more
    than STORE_HORIZON_NS ahead of the node's newest tick in ``counters['dropped_future']``;
    an input of a tick older than the newest one taken is dropped (computed, or abandoned);
    every table is bounded (:func:`file_by_stamp`).
    """

    def __init__(self, node, kinds: Sequence[str], conflict_counter: str, depth: int = 2):
        """Join the inputs ``kinds`` for ``node`` (which has a ``counters`` dict)."""
        self.node, self.counter, self.depth = node, conflict_counter, depth
        self.tables = {k: {} for k in kinds}
        self.waiting = {}                 # the ticks waiting for their inputs: {ns: message}
        self.taken_ns = None              # the newest tick whose inputs were taken
        node.counters.setdefault('abandoned_ticks', 0)
        node.counters.setdefault('dropped_future', 0)

    def file(self, kind: str, ns: int, value, newest_ns: int | None) -> bool:
        """File ``value`` of ``kind`` under tick ``ns``; return whether it is new and kept."""
        if self.taken_ns is not None and ns < self.taken_ns:
            return False                  # a tick already answered (or abandoned)
        table = self.tables[kind]
        if ns in table:
            if not _same(table[ns], value):
                self.node.counters[self.counter] += 1
            return False
        if not file_by_stamp(table, ns, value, newest_ns):
            self.node.counters['dropped_future'] += 1
            return False
        return True

    def has(self, ns: int, kinds: Sequence[str]) -> bool:
        """Return whether every input of ``kinds`` is in for tick ``ns``."""
        return all(ns in self.tables[k] for k in kinds)

    def wait(self, ns: int, msg) -> None:
        """Park tick ``ns`` (its message; a repeated tick's replaces it) until :meth:`ready`."""
        self.waiting[ns] = msg
        while len(self.waiting) > self.depth:
            del self.waiting[min(self.waiting)]
            self.node.counters['abandoned_ticks'] += 1

    def ready(self, kinds: Sequence[str]) -> list:
        """Return (and forget) the waiting ticks whose inputs ``kinds`` are in: [(ns, msg)].

        Oldest first, up to the first tick still missing an input (it and the newer ones go
        on waiting).
        """
        out = []
        while self.waiting:
            ns = min(self.waiting)
            if not self.has(ns, kinds):
                break
            out.append((ns, self.waiting.pop(ns)))
        return out

    def take(self, ns: int, kinds: Sequence[str], keep: bool = False) -> list:
        """Return the inputs ``kinds`` of tick ``ns`` and drop the older ticks.

        ``keep``: tick ``ns`` itself stays filed (a repeated tick gets the same inputs).
        """
        out = [self.tables[k][ns] for k in kinds]
        for table in self.tables.values():
            for k in [k for k in table if k < ns or (k == ns and not keep)]:
                del table[k]
        self.taken_ns = ns
        return out


class TickSequence:
    """The order of a node's ticks (joint_states stamps): next, repeated, late or early.

    ``check(ns)`` returns 'next' (after the newest, by at most ``gap_ns``: the node computes
    it and it becomes the newest), 'repeat' (the newest again: the lock-step plant
    re-publishes a tick it waits for), 'late' (before the newest) or 'early' (more than
    ``gap_ns`` after it).  Late and early ticks are not computed; ``resync`` consecutive ones,
    each after the previous by at most ``gap_ns`` (a restarted plant), start a new sequence.
    """

    def __init__(self, gap_ns: int = STORE_HORIZON_NS, resync: int = 5):
        """Start before the first tick."""
        self.gap_ns, self.resync = gap_ns, resync
        self.newest = None
        self.resyncs = 0
        self._odd = []

    def check(self, ns: int) -> str:
        """Classify tick ``ns`` (and make it the newest when it is 'next')."""
        prev = self.newest
        if prev is not None and ns == prev:
            return 'repeat'
        if prev is None or prev < ns <= prev + self.gap_ns:
            self.newest, self._odd = ns, []
            return 'next'
        odd = self._odd
        if odd and odd[-1] < ns <= odd[-1] + self.gap_ns:
            odd.append(ns)
        else:
            self._odd = odd = [ns]
        if len(odd) >= self.resync:
            self.newest, self._odd = ns, []
            self.resyncs += 1
            return 'next'
        return 'late' if ns < prev else 'early'


def load_synergy(path: str):
    """Load a synergy file and check its contents; raise ValueError naming the file.

    Beyond Synergy.load (format, keys): every array finite, T and S positive and finite, the
    series and the samples of the 8 coordinates consistent.  A truncated or corrupt .npz
    (zipfile, zlib, EOF errors) is a ValueError too.
    """
    import numpy as np

    from ..names import COORDS
    from ..synergy_file import Synergy
    try:
        syn = Synergy.load(path)
    except ValueError:
        raise
    except Exception as exc:                        # BadZipFile, zlib.error, EOFError, ...
        raise ValueError(f'{path}: not a readable synergy file ({type(exc).__name__}: '
                         f'{exc})') from None
    try:
        T, S = float(syn.meta['T']), float(syn.meta['S'])
    except (KeyError, TypeError, ValueError):
        raise ValueError(f'{path}: meta must hold numbers S and T') from None
    if not (math.isfinite(T) and T > 0 and math.isfinite(S) and S > 0):
        raise ValueError(f'{path}: S and T must be positive and finite, got S={S}, T={T}')
    n8 = len(COORDS)
    for k in syn.ARRAYS:
        a = np.asarray(getattr(syn, k))
        if a.dtype.kind not in 'biuf':
            raise ValueError(f'{path}: {k} is not numeric')
        if not np.all(np.isfinite(a)):
            raise ValueError(f'{path}: {k} holds NaN or inf')
    n = len(syn.t)
    for k in ('phi', 'dphi', 'ddphi', 'loads'):
        if np.shape(getattr(syn, k)) != (n, n8):
            raise ValueError(f'{path}: {k} must have shape ({n}, {n8}), got '
                             f'{np.shape(getattr(syn, k))}')
    if n < 2 or np.shape(syn.contact) != (n, 2) or np.shape(syn.ddphi_end) != (2, n8):
        raise ValueError(f'{path}: the contact phases or the end accelerations do not fit the '
                         f'{n} samples of the {n8} coordinates')
    return syn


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

    #: Cross-parameter rules: callables p -> reason or None, checked at start-up and on set.
    rules: Sequence[Callable[[dict], str | None]] = ()

    def __init__(self, name: str, specs: Sequence[ParameterSpec], **kwargs):
        """Declare every parameter of ``specs``; raise ValueError naming a bad one."""
        self._intra, self._intra_subs = None, []
        super().__init__(name, **kwargs)
        # composed: the per-tick topics go through the process's FIFO (nodes.intra_process)
        self._intra = intra_process.hub_for(self.context)
        self._specs = {s.name: s for s in specs}
        self.p = {}
        for s in specs:
            try:
                value = self.declare_parameter(s.name, s.default, s.descriptor()).value
            except ParameterException as exc:   # a wrong type or a value out of its range
                why = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
                raise ValueError(f'parameter {s.name}: {why}') from None
            why = s.check(value)
            if why:
                raise ValueError(f'parameter {why}')
            self.p[s.name] = value
        for rule in self.rules:
            why = rule(self.p)
            if why:
                raise ValueError(f'parameter {why}')
        self._no_sim_time()
        self.add_on_set_parameters_callback(self._on_set)
        self.counters = {'rejected_messages': 0}
        self.last_rejection = ''
        self._diag = self.create_publisher(DiagnosticArray, '/diagnostics', QOS_CONTROL)

    def create_publisher(self, msg_type, topic, qos_profile, **kwargs):
        """Create a publisher; on a topic served in the process, one that feeds its FIFO."""
        pub = super().create_publisher(msg_type, topic, qos_profile, **kwargs)
        if self._intra is not None and self._intra.serves(pub.topic_name):
            return self._intra.publisher(pub, msg_type)
        return pub

    def create_subscription(self, msg_type, topic, callback, qos_profile, **kwargs):
        """Subscribe with ``callback`` guarded: an exception never ends the node.

        During a shutdown (SIGINT, SIGTERM) a callback that publishes may meet an invalid
        context: that is ignored.  Any other exception (a message the checks let through)
        is counted in ``callback_errors`` and logged in one line; the node goes on with its
        last good data.  ``raw=True``: the callback gets the CDR bytes.  On a topic served in
        the process (composed mode, :mod:`.intra_process`) the subscription is to the
        process's FIFO, not to DDS (an :class:`.intra_process.IntraSubscription`).
        """
        raw = kwargs.get('raw', False)

        def guarded(msg):
            try:
                callback(msg)
            except Exception as exc:   # noqa: B902 - the node must outlive any message
                self._callback_failed(topic, exc)
        if self._intra is not None and not raw:
            name = self.resolve_topic_name(topic)
            if self._intra.serves(name):
                sub = self._intra.subscribe(name, msg_type, guarded)
                self._intra_subs.append(sub)
                return sub
        return super().create_subscription(msg_type, topic, guarded, qos_profile, **kwargs)

    def destroy_node(self) -> None:
        """Destroy the node and its subscriptions to the process's FIFO."""
        for sub in self._intra_subs:
            sub.destroy()
        self._intra_subs.clear()
        super().destroy_node()

    def create_timer(self, timer_period_sec, callback, *args, **kwargs):
        """Create a timer whose callback is guarded as a subscription's is."""
        def guarded():
            try:
                callback()
            except Exception as exc:   # noqa: B902 - the node must outlive a failing timer
                self._callback_failed('timer', exc)
        return super().create_timer(timer_period_sec, guarded, *args, **kwargs)

    def _callback_failed(self, where: str, exc: Exception) -> None:
        if not self.context.ok():       # a shutdown racing the callback: nothing to say
            return
        self.counters['callback_errors'] = self.counters.get('callback_errors', 0) + 1
        self.last_rejection = f'{where}: {type(exc).__name__}: {exc}'
        self.get_logger().error(f'callback on {where} failed: {type(exc).__name__}: {exc}',
                                throttle_duration_sec=1.0)

    def _no_sim_time(self) -> None:
        """Keep the node on wall time: no biped_control node reads ROS sim time.

        The plant stamps every message with its tick and the nodes compute on those stamps
        (docs/architecture.md); ``use_sim_time: true`` (a params file) would only make
        rclpy's time source parse /clock, where a corrupt (negative) clock raises inside
        rclpy.  It is switched off with a warning, and setting it later is refused.
        """
        from rclpy.parameter import Parameter
        if self.has_parameter('use_sim_time') and self.get_parameter('use_sim_time').value:
            self.set_parameters([Parameter('use_sim_time', value=False)])
            self.get_logger().warning('use_sim_time ignored: biped_control nodes run on the '
                                      "stamps of the plant's ticks, not on ROS sim time")

    def _on_set(self, params) -> SetParametersResult:
        new = dict(self.p)
        for prm in params:
            if prm.name == 'use_sim_time' and prm.value:
                why = 'use_sim_time: biped_control nodes do not run on ROS sim time'
                return SetParametersResult(successful=False, reason=why)
            s = self._specs.get(prm.name)
            if s is None:
                continue
            why = s.check(prm.value)
            if why:
                self.get_logger().warning(f'rejected parameter change: {why}')
                return SetParametersResult(successful=False, reason=why)
            new[prm.name] = prm.value
        for rule in self.rules:
            why = rule(new)
            if why:
                self.get_logger().warning(f'rejected parameter change: {why}')
                return SetParametersResult(successful=False, reason=why)
        for prm in params:
            if prm.name in self._specs:
                self.p[prm.name] = prm.value
        return SetParametersResult(successful=True)

    def reject(self, what: str) -> None:
        """Count and log (throttled) a rejected message; the node keeps its last good data.

        Counted in ``rejected_messages`` and, when ``what`` starts with ``<topic>: ``, in
        ``rejected_<topic>`` too (both in /diagnostics).
        """
        self.counters['rejected_messages'] += 1
        head, sep, _ = what.partition(':')
        if sep and head.isidentifier():
            key = f'rejected_{head}'
            self.counters[key] = self.counters.get(key, 0) + 1
        self.last_rejection = what
        self.get_logger().warning(f'rejected message: {what}', throttle_duration_sec=1.0)

    def publish_diagnostics(self, level: int = DiagnosticStatus.OK, message: str = 'ok',
                            values: dict | None = None) -> None:
        """Publish one DiagnosticStatus for this node with its counters and ``values``."""
        if self.counters['rejected_messages'] and level == DiagnosticStatus.OK:
            level, message = DiagnosticStatus.WARN, f'rejected messages: {self.last_rejection}'
        if self.counters.get('callback_errors') and level != DiagnosticStatus.ERROR:
            level, message = DiagnosticStatus.ERROR, f'callback errors: {self.last_rejection}'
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
    _finished.clear()
    rclpy.get_default_context().on_shutdown(_exit_watchdog)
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
    except (RuntimeError, RCLError) as exc:
        if rclpy.ok():          # not a signal's shutdown racing the executor: say it
            name = node.get_name() if node is not None else 'biped_control'
            print(f'[{name}] error: {type(exc).__name__}: {exc}', file=sys.stderr)
            return 1
    finally:
        _finished.set()
        try:
            if node is not None:
                node.destroy_node()
        except (RuntimeError, RCLError):        # pragma: no cover - shutdown race
            pass
        rclpy.try_shutdown()
    return 0


#: Wall time (s) a process may take to end after SIGINT / SIGTERM shut its context down.
EXIT_GRACE_S = 5.0


def _exit_watchdog() -> None:
    """On context shutdown (SIGINT, SIGTERM): end the process if it has not ended in time.

    rclpy's signal handler only shuts the context down; a main thread busy in native code
    (seen once: a function generator that ignored both signals until SIGKILL) would never
    return to Python.  A daemon thread ends the process after EXIT_GRACE_S instead.
    """
    import os

    def _later():
        if not _finished.wait(EXIT_GRACE_S):
            print(f'biped_control: still running {EXIT_GRACE_S:g} s after the shutdown; '
                  'exiting', file=sys.stderr)
            os._exit(0)
    threading.Thread(target=_later, daemon=True, name='exit_watchdog').start()


#: Set when run_node has left its spin (the watchdog then has nothing to do).
_finished = threading.Event()


def check_joint_states(msg: JointState) -> tuple[np.ndarray, np.ndarray] | str:
    """Return (q, dq) in COORDS order from a joint state, or why it is rejected."""
    names = list(msg.name)
    if len(names) != len(COORDS) or set(names) != set(COORDS):
        unknown = sorted(set(names) - set(COORDS))[:3]
        return f'joint_states: names must be COORDS (unknown {unknown}, got {len(names)})'
    if len(msg.position) != len(names) or len(msg.velocity) != len(names):
        return 'joint_states: names, positions and velocities do not match'
    if valid_stamp_ns(msg.header.stamp) is None:
        return 'joint_states: stamp before 0 or nanosec >= 1e9'
    idx = [names.index(c) for c in COORDS]
    q = np.asarray(msg.position, float)[idx]
    dq = np.asarray(msg.velocity, float)[idx]
    if not (np.all(np.abs(q) <= POSITION_LIMIT) and np.all(np.abs(dq) <= RATE_LIMIT)):
        return 'joint_states: NaN, inf or implausible angles or rates'
    return q, dq


def count_sequence(node, ticks: TickSequence, ns: int) -> str:
    """Classify tick ``ns`` with ``ticks``; count late, early and resynchronised ticks."""
    kind = ticks.check(ns)
    if kind in ('late', 'early'):
        node.counters[f'{kind}_states'] += 1
    node.counters['resyncs'] = ticks.resyncs
    node.newest_ns = ticks.newest
    return kind


def check_imu(msg: Imu) -> tuple[np.ndarray, np.ndarray] | str:
    """Return (gyro (3,), unit quaternion w x y z (4,)) of an IMU message, or why not."""
    o, w = msg.orientation, msg.angular_velocity
    quat = np.array([o.w, o.x, o.y, o.z], float)
    gyro = np.array([w.x, w.y, w.z], float)
    if not (np.all(np.isfinite(quat)) and np.all(np.abs(gyro) <= RATE_LIMIT)):
        return 'imu: NaN, inf or an implausible rate'
    if valid_stamp_ns(msg.header.stamp) is None:
        return 'imu: stamp before 0 or nanosec >= 1e9'
    n = float(np.linalg.norm(quat))
    if abs(n - 1.0) > 1e-3:
        return f'imu: orientation is not a unit quaternion (|q| = {n:.3g})'
    return gyro, quat / n


def check_foot_forces(msg: JointState) -> np.ndarray | str:
    """Return the six pad forces (TRANSDUCER_ORDER) of a foot_forces message, or why not."""
    if list(msg.name) != list(TRANSDUCER_ORDER):
        return f'foot_forces: names must be {list(TRANSDUCER_ORDER)}'
    if len(msg.effort) != len(TRANSDUCER_ORDER):
        return f'foot_forces: {len(msg.effort)} values, expected {len(TRANSDUCER_ORDER)}'
    f = np.asarray(msg.effort, float)
    if not np.all(np.abs(f) <= VALUE_LIMIT):
        return 'foot_forces: NaN, inf or implausible forces'
    if valid_stamp_ns(msg.header.stamp) is None:
        return 'foot_forces: stamp before 0 or nanosec >= 1e9'
    return f
