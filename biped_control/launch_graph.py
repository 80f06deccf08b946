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

"""``launch_graph``: start the node graph of Fig. 18 from one YAML file (config/graph.yaml).

Composed mode: every node in this process under one rclpy EventsExecutor (about ten times
cheaper per callback than SingleThreadedExecutor here, docs/architecture.md).  Processes mode:
one child process per node (``python -m biped_control.nodes.<node> --ros-args -p ...``), all
ended cleanly on Ctrl-C or when one dies (the launcher says which).  In both, the launcher's
own ``scenario`` node sends the scenario's stamped events (a push, a change of S and T) and,
with ``bag: true``, its ``recorder`` node writes a rosbag2 MCAP of the topics; the run folder
gets ``summary.json`` and the plots.  No dependency on ros2 launch.
"""

from __future__ import annotations

import argparse
import json
import math
import os
from pathlib import Path
import signal
import struct
import subprocess
import sys
import time

import numpy as np

from .model import COORDS
from .params import ConfigError, get, load_yaml
from .synergy import Synergy

LEG_AND_TRUNK = COORDS   # one function generator and one servo per drive

#: The keys of a graph file (another key, e.g. a misspelt ``durration``, is an error).
GRAPH_KEYS = ('synergy_file', 'mode', 'timing', 'control_period', 'duration', 'feedforward',
              'compensation', 'bandwidth_hz', 'frontal_bandwidth_hz', 'out', 'bag',
              'clock_period', 'push', 'gait_change', 'synergy_library', 'steps',
              'stall_timeout', 'sensor_delay')
#: Wall time (s) without a tick after which a graph that has started counts as hung (the
#: default of ``stall_timeout``).  Before the plant's first tick the limit is STARTUP_S or
#: four stall_timeouts, whichever is longer (18 processes take 10 s to start on 2 busy cores).
STALL_TIMEOUT_S = 30.0
STARTUP_S = 60.0


def _unknown_keys(d: dict, allowed, where: str) -> None:
    extra = sorted(str(k) for k in d if k not in allowed)
    if extra:
        raise ConfigError(f'{where}: unknown key(s) {", ".join(extra)} (known: '
                          f'{", ".join(allowed)})')


def load_graph_config(path: str | None) -> dict:
    """Read and validate the graph file; errors name the key."""
    from .params import default_config_path
    p = Path(path) if path else default_config_path('graph.yaml')
    data = load_yaml(p)
    try:
        g = get(data, 'graph', '', 'map')
        extra = sorted(str(k) for k in data if k != 'graph')
        if extra:
            raise ConfigError(f'unknown top-level key(s) {", ".join(extra)}')
        _unknown_keys(g, GRAPH_KEYS, 'graph')
        cfg = {
            'synergy_file': get(g, 'synergy_file', 'graph', 'str'),
            'mode': get(g, 'mode', 'graph', 'str'),
            'timing': get(g, 'timing', 'graph', 'str'),
            'control_period': get(g, 'control_period', 'graph', lo=1e-4, hi=0.05),
            'duration': get(g, 'duration', 'graph', lo=0.0, hi=3600.0),
            'feedforward': get(g, 'feedforward', 'graph', 'bool'),
            'compensation': get(g, 'compensation', 'graph', 'str'),
            'bandwidth_hz': get(g, 'bandwidth_hz', 'graph', lo=0.1, hi=20.0),
            'frontal_bandwidth_hz': get(g, 'frontal_bandwidth_hz', 'graph', lo=0.1, hi=20.0),
            'out': get(g, 'out', 'graph', 'str'),
            'bag': get(g, 'bag', 'graph', 'bool'),
            'clock_period': get(g, 'clock_period', 'graph', lo=0.0, hi=0.05, default=0.02),
            'sensor_delay': get(g, 'sensor_delay', 'graph', lo=0.0, hi=0.1, default=0.0),
            'stall_timeout': get(g, 'stall_timeout', 'graph', lo=1.0, hi=3600.0,
                                 default=STALL_TIMEOUT_S),
            'push': None,
            'gait_change': None,
            'synergy_library': [str(x) for x in get(g, 'synergy_library', 'graph', 'list',
                                                    default=[])],
        }
        change = g.get('gait_change')
        if change is not None:
            gp = 'graph.gait_change'
            get(g, 'gait_change', 'graph', 'map')
            _unknown_keys(change, ('t', 'S', 'T'), gp)
            cfg['gait_change'] = {'t': get(change, 't', gp, lo=0.0, hi=1e6),
                                  'S': get(change, 'S', gp, lo=0.0, lo_open=True, hi=5.0),
                                  'T': get(change, 'T', gp, lo=0.0, lo_open=True, hi=20.0)}
        steps = get(g, 'steps', 'graph', 'int', lo=0, hi=100000, default=0)
        cfg['steps'] = steps
        push = g.get('push')
        if push is not None:
            pp = 'graph.push'
            get(g, 'push', 'graph', 'map')
            _unknown_keys(push, ('t', 'body', 'force'), pp)
            force = get(push, 'force', pp, 'list')
            if len(force) != 3 or not all(isinstance(f, (int, float)) and math.isfinite(f)
                                          for f in force):
                raise ConfigError('graph.push.force: must be three finite numbers (N)')
            cfg['push'] = {'t': get(push, 't', pp, lo=0.0, hi=1e6),
                           'body': get(push, 'body', pp, 'str'),
                           'force': [float(f) for f in force]}
    except ConfigError as exc:
        raise ConfigError(f'{p}: {exc}') from None
    for key, allowed in (('mode', ('composed', 'processes')),
                         ('timing', ('lockstep', 'realtime')),
                         ('compensation', ('none', 'gyro', 'transducer', 'auto'))):
        if cfg[key] not in allowed:
            raise ConfigError(f'{p}: graph.{key}: must be one of {", ".join(allowed)}, '
                              f'got {cfg[key]!r}')
    return cfg


def clock_every(cfg: dict) -> int:
    """Return the plant's ``clock_every``: /clock every ``clock_period`` s (at least every tick).

    Only the program publishers (function generators, load feedforward) read /clock, and they
    need it at their publish period, not every tick: each /clock message costs one callback in
    each of them (nine processes in processes mode).
    """
    return max(1, int(round(cfg['clock_period'] / cfg['control_period'])))


def node_plan(cfg: dict) -> list:
    """Return [(module, class name, node name, parameters)] of the graph."""
    # no node needs ROS sim time: the plant stamps every message with its tick, the servos and
    # feedback blocks run on those stamps, and the program publishers on /clock messages
    common = {'synergy_file': cfg['synergy_file'], 'use_sim_time': False}
    library = {'synergy_library': ','.join(cfg.get('synergy_library', []))}
    servo = {'bandwidth_hz': cfg['bandwidth_hz'],
             'frontal_bandwidth_hz': cfg['frontal_bandwidth_hz']}
    plan = [('plant_simulator', 'PlantSimulator', 'plant_simulator',
             {**common, 'mode': cfg['timing'],
              'control_period': cfg['control_period'], 'duration': cfg['duration'],
              'clock_every': clock_every(cfg), 'sensor_delay': cfg.get('sensor_delay', 0.0)}),
            ('load_feedforward', 'LoadFeedforward', 'load_feedforward',
             {**common, **servo, **library})]
    for j in LEG_AND_TRUNK:
        plan.append(('function_generator', 'FunctionGenerator', f'fg_{j}',
                     {**common, **library, 'joint': j}))
        plan.append(('joint_servo', 'JointServo', f'servo_{j}',
                     {**common, **servo, 'joint': j,
                      'control_period': cfg['control_period'],
                      'use_feedforward': cfg['feedforward'],
                      'use_compensation': cfg['compensation'] != 'none',
                      'sync_compensation': cfg['timing'] == 'lockstep'}))
    # the plant starts once every program publisher hears /clock and every tick reader is in
    plan[0][3]['start_clock_subscribers'] = 1 + len(LEG_AND_TRUNK)
    plan[0][3]['start_push_publishers'] = int(bool(cfg.get('push')))   # the scenario node
    plan[0][3]['start_state_subscribers'] = len(LEG_AND_TRUNK) + bool(cfg.get('bag')) \
        + 2 * (cfg['compensation'] != 'none')
    if cfg['compensation'] != 'none':
        plan.append(('transducer_feedback', 'TransducerFeedback', 'transducer_feedback',
                     {**common, **library, 'sync': cfg['timing'] == 'lockstep'}))
        plan.append(('compensator', 'CompensatorNode', 'compensator',
                     {**common, **library, 'mode': cfg['compensation'],
                      'sync': cfg['timing'] == 'lockstep'}))
    return plan


def _ros_value(v) -> str:
    """Return ``v`` as the YAML value of a ``-p name:=value`` override."""
    if isinstance(v, bool):
        return 'true' if v else 'false'
    if v == '':
        return "''"
    return str(v)


#: The nodes that subscribe ``gait_command`` (the scenario waits for all of them).
GAIT_FOLLOWERS = ('function_generator', 'load_feedforward', 'transducer_feedback',
                  'compensator')


def make_scenario(cfg: dict, plan: list, log=print, context_kwargs: dict | None = None):
    """Return the launcher's own node: it sends the scenario's events, stamped with their time.

    A push (geometry_msgs/WrenchStamped on ``push``) and a change of S and T
    (geometry_msgs/Vector3Stamped on ``gait_command``) are each published once, as soon as all
    their subscribers are matched (the plant; every generator and the feedforward), stamped
    with the scenario's time: the plant applies a push from its stamp on and the generators
    switch at the step boundary after theirs, so when the event was sent does not matter and
    a lock-step run repeats exactly, in either mode.  The node also collects the nodes'
    diagnostics (``switch_time``, and the plant's progress in processes mode).
    """
    from geometry_msgs.msg import Vector3Stamped, WrenchStamped
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.clock import Clock, ClockType
    from rclpy.node import Node

    from .nodes.common import QOS_CONTROL

    node = Node('scenario', **(context_kwargs or {}))
    node.events = []                  # [publisher, message, subscribers needed, description]
    node.diagnostics = {}             # node name -> {key: value} of its newest status

    def stamped(msg, t):
        ns = int(round(t * 1e9))
        msg.header.stamp.sec, msg.header.stamp.nanosec = ns // 1_000_000_000, ns % 1_000_000_000
        return msg

    if cfg.get('push'):
        pu = cfg['push']
        w = stamped(WrenchStamped(), pu['t'])
        w.header.frame_id = pu['body']
        w.wrench.force.x, w.wrench.force.y, w.wrench.force.z = pu['force']
        node.events.append([node.create_publisher(WrenchStamped, 'push', QOS_CONTROL), w, 1,
                            f"push {pu['force']} N on {pu['body']} at t = {pu['t']:g} s"])
    if cfg.get('gait_change'):
        gc = cfg['gait_change']
        v = stamped(Vector3Stamped(), gc['t'])
        v.vector.x, v.vector.y = gc['S'], gc['T']
        need = sum(1 for mod, *_ in plan if mod in GAIT_FOLLOWERS)
        node.events.append([node.create_publisher(Vector3Stamped, 'gait_command', QOS_CONTROL),
                            v, need, f"gait command S = {gc['S']:g}, T = {gc['T']:g} "
                            f"stamped t = {gc['t']:g} s"])

    def send():
        # the timer may fire once more while Ctrl-C shuts the context down: then do nothing
        if not node.context.ok():
            return
        try:
            for ev in list(node.events):
                pub, msg, need, what = ev
                if pub.get_subscription_count() >= need:
                    pub.publish(msg)
                    node.events.remove(ev)
                    log(f'  sent {what}')
        except Exception:                    # noqa: B902 - rclpy raises several kinds here
            if node.context.ok():
                raise

    def on_diag(msg):
        for st in msg.status:
            node.diagnostics[st.name.lstrip('/')] = {kv.key: kv.value for kv in st.values}

    node.create_subscription(DiagnosticArray, '/diagnostics', on_diag, QOS_CONTROL)
    node.create_timer(0.02, send, clock=Clock(clock_type=ClockType.STEADY_TIME))
    return node


def _die_with_parent() -> None:
    """In a child before exec: get SIGTERM when the launcher dies, even by SIGKILL (Linux).

    The children run in a session of their own, so that a terminal's Ctrl-C reaches only the
    launcher, which then ends them in order; this keeps them from outliving it.
    """
    try:
        import ctypes
        ctypes.CDLL('libc.so.6', use_errno=True).prctl(1, signal.SIGTERM)   # PR_SET_PDEATHSIG
    except (OSError, AttributeError):      # pragma: no cover - not Linux/glibc
        pass


def run_processes(cfg: dict, log=print, bag_path: Path | None = None,
                  result_file: Path | None = None) -> dict:
    """Start one process per node; stop all on Ctrl-C or when one dies; return the result.

    The launcher itself runs the scenario node (and the recorder, with ``bag_path``); the plant
    writes its tick count, sim and wall time to ``result_file`` when it reaches the duration.
    ``status`` in the result: 0 upright at the end, 1 fallen or a node died, 130 interrupted.
    """
    import rclpy
    from rclpy.executors import ExternalShutdownException

    from .nodes.common import make_executor
    from .nodes.plant_simulator import UNSTABLE_STATUS
    procs = []
    env = dict(os.environ)
    # no node renders: without MUJOCO_GL, `import mujoco` probes for GLFW by running
    # `python -c` helpers, which print a BrokenPipeError traceback into our output when
    # Ctrl-C ends a node still starting up
    if not env.get('MUJOCO_GL'):
        env['MUJOCO_GL'] = 'disable'
    plan = node_plan(cfg)
    rclpy.init()
    nodes = []
    res = {'mode': 'processes', 'timing': cfg['timing'], 'status': 1, 'died': None}
    try:
        scenario = make_scenario(cfg, plan, log)
        nodes.append(scenario)
        if bag_path is not None:
            nodes.append(make_recorder({}, bag_path))
        ex = make_executor()
        for n in nodes:
            ex.add_node(n)

        def start(mod, name, params):
            cmd = [sys.executable, '-m', f'biped_control.nodes.{mod}', '--ros-args',
                   '-r', f'__node:={name}']
            for k, v in params.items():
                cmd += ['-p', f'{k}:={_ros_value(v)}']
            procs.append((name, subprocess.Popen(cmd, env=env, start_new_session=True,
                                                 preexec_fn=_die_with_parent)))

        for mod, _, name, params in plan[1:]:
            start(mod, name, params)
        # the plant last, once a gait command has reached every follower: the run then does
        # not depend on how long discovery took (the push is gated by the plant itself)
        end = time.monotonic() + 120.0
        while any(ev[3].startswith('gait') for ev in scenario.events) and rclpy.ok() \
                and time.monotonic() < end and all(p.poll() is None for _, p in procs):
            ex.spin_once(timeout_sec=0.05)
        mod, _, name, params = plan[0]
        params = {**params, 'exit_when_done': True}
        if result_file is not None:
            params['result_file'] = str(result_file)
        start(mod, name, params)
        procs.insert(0, procs.pop())
        log(f'launch_graph: {len(procs)} processes started')
        t0 = last = time.monotonic()
        limit = cfg['duration'] * 50 + 60 if cfg['duration'] else math.inf
        watch = ProgressWatch(cfg.get('stall_timeout', STALL_TIMEOUT_S))
        while rclpy.ok():
            ex.spin_once(timeout_sec=0.05)
            for name, p in procs:
                rc = p.poll()
                if rc is None:
                    continue
                if name == 'plant_simulator' and rc in (0, 3):
                    log('launch_graph: the plant reached the end of the scenario'
                        + (' (fallen)' if rc == 3 else ''))
                    res['status'] = 0 if rc == 0 else 1
                    if rc == 3:
                        res['reason'] = 'the biped fell'
                elif name == 'plant_simulator' and rc == UNSTABLE_STATUS:
                    res['reason'] = 'the simulation became unstable (see the plant\'s result)'
                    log(f"launch_graph: {res['reason']}; stopping the rest")
                else:
                    log(f'launch_graph: {name} died (exit status {rc}); stopping the rest')
                    res['died'] = name
                    res['reason'] = f'{name} died (exit status {rc})'
                return res
            d = scenario.diagnostics.get('plant_simulator', {})
            # the stall limit once the plant steps: before, late joiners may hold tick 0
            ticks = _number(d.get('ticks'))
            why = watch.check(ticks + 1 if ticks is not None and d.get('started') == 'True'
                              else None)
            if why is None and time.monotonic() - t0 > limit:
                why = f'time-out: the run took longer than {limit:g} s of wall time'
            if why is not None:
                log(f'launch_graph: {why}; stopping every node')
                res['reason'] = why
                return res
            if time.monotonic() - last > 2.0:
                last = time.monotonic()
                if d:
                    log(f"  t = {_number(d.get('sim_time')) or 0.0:.2f} s sim, "
                        f"{d.get('ticks')} ticks")
        raise KeyboardInterrupt
    except (KeyboardInterrupt, ExternalShutdownException):
        log('launch_graph: interrupted; stopping every node')
        res['status'] = 130
        res['reason'] = 'interrupted'
        return res
    finally:
        for _, p in procs:
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)     # a node ends its spin; one still importing
                # its modules just ends (SIGINT would print a KeyboardInterrupt traceback)
                p.send_signal(signal.SIGCONT)     # a stopped one (SIGSTOP) can handle it
        deadline = time.monotonic() + 5.0
        for _, p in procs:
            try:
                p.wait(max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        for n in nodes:
            if hasattr(n, 'bag'):
                n.bag.close()             # first: the bag's metadata, whatever follows
        res['switch_times'] = _switch_times(scenario.diagnostics) if nodes else {}
        if result_file is not None and Path(result_file).exists():
            try:
                plant = json.loads(Path(result_file).read_text())
                res.update({k: v for k, v in plant.items() if k != 'status'})
                if plant.get('unstable'):
                    res['reason'] = plant['unstable']
            except (OSError, ValueError) as exc:
                res['reason'] = f"{res.get('reason', '')}; unreadable plant result ({exc})"
        for n in nodes:
            n.destroy_node()
        rclpy.try_shutdown()


def _number(v) -> float | None:
    """Return a diagnostics value as a finite float, or None (a non-numeric value)."""
    try:
        x = float(v)
    except (TypeError, ValueError):
        return None
    return x if math.isfinite(x) else None


def _switch_times(diagnostics: dict) -> dict:
    """Return {node: switch time} from the nodes' diagnostics (non-numeric values skipped)."""
    out = {}
    for n, d in diagnostics.items():
        x = _number(d.get('switch_time'))
        if x is not None:
            out[n] = x
    return out


class ProgressWatch:
    """Tell a hung graph: no first tick within STARTUP_S, or no new tick for ``stall_s``."""

    def __init__(self, stall_s: float, startup_s: float | None = None):
        """Start the clock now (wall, monotonic); start-up: STARTUP_S or 4 ``stall_s``."""
        self.stall_s = float(stall_s)
        self.startup_s = max(STARTUP_S, 4.0 * self.stall_s) if startup_s is None \
            else float(startup_s)
        self.t_start = self.t_last = time.monotonic()
        self.ticks = None

    def check(self, ticks) -> str | None:
        """Feed the newest tick count (None: unknown yet); return why the graph is hung."""
        now = time.monotonic()
        if ticks is not None and ticks != self.ticks:
            self.ticks, self.t_last = ticks, now
            return None
        if not self.ticks:
            if now - self.t_start > self.startup_s:
                return f'no progress: the plant made no tick within {self.startup_s:g} s'
            return None
        if now - self.t_last > self.stall_s:
            return (f'no progress: no tick for {self.stall_s:g} s at tick {int(self.ticks)} '
                    '(a node stopped, or a message it waits for never came)')
        return None


def _cdr_stamp_ns(data: bytes) -> int | None:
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
    from rclpy.node import Node
    import importlib

    from .nodes.common import QOS_RECORD
    from .recording import BagWriter, RECORDED, STAMPED

    node = Node('recorder', **context_kwargs)
    node.bag = BagWriter(bag_path)
    node.newest_ns = 0
    for topic, ty in RECORDED.items():
        def cb(data, topic=topic, stamped=ty in STAMPED):
            if stamped:
                ns = _cdr_stamp_ns(data)
                if ns is not None:      # a bad stamp (before 0): the newest good one
                    node.newest_ns = ns
            node.bag.write(topic, node.newest_ns, data)
        pkg, _, name = ty.split('/')
        msg_type = getattr(importlib.import_module(f'{pkg}.msg'), name)
        node.create_subscription(msg_type, topic, cb, QOS_RECORD, raw=True)
    return node


def scenario_main(argv=None) -> int:
    """``graph_scenario``: the scenario and recorder nodes as a process, for graph.launch.py.

    launch/graph.launch.py starts the node plan; this process sends the graph file's stamped
    events (a push, a change of S and T) and, with ``--bag``, records the bag, until shut down.
    """
    import rclpy
    from rclpy.executors import ExternalShutdownException

    from .nodes.common import make_executor, spin_until
    ap = argparse.ArgumentParser(prog='graph_scenario', description=scenario_main.__doc__
                                 .splitlines()[0])
    ap.add_argument('--config', default=None, help='graph file (default config/graph.yaml)')
    ap.add_argument('--bag', default=None, help='record a rosbag2 (MCAP) into this new folder')
    argv = list(sys.argv[1:] if argv is None else argv)
    a = ap.parse_args(argv[:argv.index('--ros-args')] if '--ros-args' in argv else argv)
    try:
        cfg = load_graph_config(a.config)
    except ConfigError as exc:
        print(f'graph_scenario: error: {exc}', file=sys.stderr)
        return 2
    rclpy.init(args=argv)
    nodes = []
    try:
        nodes.append(make_scenario(cfg, node_plan(cfg)))
        if a.bag:
            nodes.append(make_recorder({}, Path(a.bag)))
        ex = make_executor()
        for n in nodes:
            ex.add_node(n)
        spin_until(ex)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        for n in nodes:
            if hasattr(n, 'bag'):
                n.bag.close()
            n.destroy_node()
        rclpy.try_shutdown()
    return 0


def run_composed(cfg: dict, log=print, bag_path: Path | None = None) -> dict:
    """Run every node in this process under one executor until the plant's duration."""
    import importlib

    import rclpy
    from rclpy.clock import Clock, ClockType
    from rclpy.executors import ExternalShutdownException
    from rclpy.parameter import Parameter
    from rclpy.task import Future

    from .nodes.common import make_executor, spin_until
    rclpy.init()
    nodes = []
    try:
        plan = node_plan(cfg)
        for mod, cls, name, params in plan:
            k = getattr(importlib.import_module(f'biped_control.nodes.{mod}'), cls)
            over = [Parameter(n, value=v) for n, v in params.items()]
            remap = ['--ros-args', '-r', f'__node:={name}']
            nodes.append(k(parameter_overrides=over, cli_args=remap))
        plant = nodes[0]
        if bag_path is not None:
            nodes.append(make_recorder({}, bag_path))
        nodes.append(make_scenario(cfg, plan, log))
        ex = make_executor()
        for n in nodes:
            ex.add_node(n)
        t_wall = time.perf_counter()

        def progress():
            w = plant.stepping_wall_s()
            log(f'  t = {plant.sim_time:.2f} s sim, {plant.tick} ticks'
                + (f', {plant.sim_time / w:.2f}x real time' if w else ''))

        wall_clock = Clock(clock_type=ClockType.STEADY_TIME)
        nodes[-1].create_timer(2.0, progress, clock=wall_clock)
        stop = Future()
        plant.done.add_done_callback(lambda f: stop.done() or stop.set_result('done'))
        watch = ProgressWatch(cfg.get('stall_timeout', STALL_TIMEOUT_S))

        def check():
            # tick 0 published counts as progress: from then on the servos must answer
            why = watch.check(plant.tick + 1 if plant._first_done else None)
            if why is not None and not stop.done():
                missing = sorted(set(COORDS) - set(plant.pending))
                stop.set_result(f'{why}; at t = {plant.sim_time:.3f} s the plant waits for '
                                f'commands from {missing}')
        nodes[-1].create_timer(0.5, check, clock=wall_clock)
        try:
            spin_until(ex, stop)
        except (KeyboardInterrupt, ExternalShutdownException):
            pass
        interrupted = not stop.done()
        if interrupted:
            log('launch_graph: interrupted; stopping every node')
        wall = time.perf_counter() - t_wall
        res = {**plant.result(), 'launch_wall_s': wall, 'mode': 'composed',
               'timing': cfg['timing'],
               'switch_times': {n.get_name(): n.switch_time for n in nodes
                                if getattr(n, 'switch_time', None) is not None},
               'executor': type(ex).__name__}
        if interrupted:
            res.update(status=130, reason='interrupted')
        elif stop.result() != 'done':
            res.update(status=1, reason=stop.result())
            log(f'launch_graph: {stop.result()}')
        elif plant.unstable:
            res.update(status=1, reason=plant.unstable)
        else:
            res['status'] = 1 if plant.fell else 0
            if plant.fell:
                res['reason'] = 'the biped fell'
        return res
    finally:
        for n in nodes:
            if hasattr(n, 'bag'):
                n.bag.close()
        for n in nodes:
            n.destroy_node()
        rclpy.try_shutdown()


def reference_program(cfg: dict):
    """Return the program the run should have followed: the synergy, or its schedule.

    With a gait change the schedule switches at the step boundary after the command's stamp,
    as every generator does (biped_control.schedule.GaitSchedule.request).
    """
    syn = Synergy.load(cfg['synergy_file'])
    gc = cfg.get('gait_change')
    if not gc:
        return syn
    from .schedule import GaitSchedule
    sch = GaitSchedule(syn, 0.0)
    new = [s for s in (Synergy.load(p) for p in cfg['synergy_library'])
           if abs(s.meta['S'] - gc['S']) < 1e-6 and abs(s.meta['T'] - gc['T']) < 1e-6]
    if new:
        sch.request(gc['t'], new[0])
    return sch


def summarize(cfg: dict, res: dict, bag: Path, out: Path) -> dict:
    """Add the tracking error and the ZMP figures of the recorded run to ``res``; plot them."""
    from .model import BipedModel
    from .recording import (measured_zmp, read_run, run_plots, tracking, zmp_plot,
                            zmp_tracking)
    ref = reference_program(cfg)
    run = read_run(bag)
    if len(run['t']):
        res['rms_joint_error_deg'] = dict(zip(COORDS, tracking(run, ref)['rms_deg'].tolist()))
        run_plots(run, Synergy.load(cfg['synergy_file']), out)
        bm = BipedModel()
        zmp_plot(run, ref, bm, out)
        from .video import pictures
        res.update(pictures(run, bm, bag, out))  # walk.gif, the biped as markers in the bag
        z = measured_zmp(run, bm)
        res['ticks_with_a_foot_on_an_edge'] = float(np.mean(
            [not (lo[:3].all() or lo[3:].all()) for lo in z['loaded']]))
        zt = zmp_tracking(run, Synergy.load(cfg['synergy_file']), bm)
        res['zmp_error_single_support_m'] = {k: zt[k] for k in ('median', 'p95')}
        res['ticks_without_ground_force'] = zt['ticks_without_support']
        res['transducer_valid_in_single_support'] = zt['transducer_valid']
    return res


def check_graph(cfg: dict) -> None:
    """Check what the graph file names: files, the time step, the push, the gait change.

    Raises ValueError (ConfigError) naming the key: a synergy file that is missing, corrupt
    or holds NaN (nodes.common.load_synergy), a control_period that is no multiple of the
    model time step, a push on a body the model lacks or beyond ``limits.max_push_force``, a
    gait change to an (S, T) that no synergy of the library has.
    """
    import mujoco

    from .model import BipedModel
    from .nodes.common import load_synergy
    from .params import load_limits
    syns = [load_synergy(cfg['synergy_file'])] + [load_synergy(p)
                                                  for p in cfg['synergy_library']]
    bm = BipedModel()
    ts = float(bm.model.opt.timestep)
    ratio = cfg['control_period'] / ts
    if round(ratio) < 1 or abs(ratio - round(ratio)) > 1e-6:
        raise ConfigError(f"graph.control_period: {cfg['control_period']} s must be an "
                          f'integer multiple of the model timestep {ts} s')
    ratio = cfg.get('sensor_delay', 0.0) / ts
    if abs(ratio - round(ratio)) > 1e-6:
        raise ConfigError(f"graph.sensor_delay: {cfg['sensor_delay']} s must be an integer "
                          f'multiple of the model timestep {ts} s')
    pu = cfg.get('push')
    if pu:
        if mujoco.mj_name2id(bm.model, mujoco.mjtObj.mjOBJ_BODY, pu['body']) <= 0:
            raise ConfigError(f"graph.push.body: the model has no body {pu['body']!r}")
        lim = load_limits().max_push_force
        if float(np.linalg.norm(pu['force'])) > lim:
            raise ConfigError(f'graph.push.force: beyond limits.max_push_force = {lim:g} N '
                              '(config/biped.yaml)')
    gc = cfg.get('gait_change')
    if gc and not any(abs(s.meta['S'] - gc['S']) < 1e-6 and abs(s.meta['T'] - gc['T']) < 1e-6
                      for s in syns):
        have = ', '.join(f"(S={s.meta['S']:g}, T={s.meta['T']:g})" for s in syns)
        raise ConfigError(f"graph.gait_change: no synergy for S={gc['S']:g}, T={gc['T']:g} "
                          f'in synergy_file and synergy_library (have {have})')


def run_folder(out: str) -> Path:
    """Make and return a new run folder ``out/<time>`` (``-2``, ``-3`` ... when it exists)."""
    base = Path(out)
    if base.exists() and not base.is_dir():
        raise ConfigError(f'graph.out: {base} exists and is not a directory')
    stamp = time.strftime('%Y%m%d-%H%M%S')
    for k in range(1, 1000):
        folder = base / (stamp if k == 1 else f'{stamp}-{k}')
        try:
            folder.mkdir(parents=True)
            return folder
        except FileExistsError:
            continue
        except OSError as exc:
            raise ConfigError(f'graph.out: cannot make {folder}: {exc.strerror}') from None
    raise ConfigError(f'graph.out: no free run folder name in {base}')  # pragma: no cover


def write_summary(out: Path, res: dict) -> None:
    """Write ``summary.json`` (every run, whatever its end: ``status`` and ``reason``)."""
    (out / 'summary.json').write_text(json.dumps(res, indent=2, default=_json_default))


def _json_default(v):
    try:
        return float(v)
    except (TypeError, ValueError):
        return str(v)


def main(argv=None) -> int:
    """Run the graph; exit 0 when the scenario ran to its end upright, else non-zero.

    Exit status: 0 upright at the end; 1 fallen, a node died, the simulation became unstable
    or the graph made no progress (``stall_timeout``, 30 s without a tick; 120 s to the first
    tick: ProgressWatch); 2 a bad graph file, synergy file or parameter (one line, no
    traceback); 130 interrupted.  ``summary.json`` is written in every case once the run
    folder exists, with ``status`` and, unless the walk ended upright, ``reason``.
    """
    ap = argparse.ArgumentParser(prog='launch_graph', description=__doc__.splitlines()[0])
    ap.add_argument('--config', default=None, help='graph file (default config/graph.yaml)')
    ap.add_argument('--mode', choices=('composed', 'processes'), default=None)
    ap.add_argument('--duration', type=float, default=None, help='sim seconds to walk')
    a = ap.parse_args(argv)
    try:
        cfg = load_graph_config(a.config)
        if a.mode:
            cfg['mode'] = a.mode
        if a.duration is not None:
            if not (math.isfinite(a.duration) and 0.0 <= a.duration <= 3600.0):
                raise ConfigError(f'--duration: must be in [0, 3600] s, got {a.duration}')
            cfg['duration'] = a.duration
        check_graph(cfg)
    except ValueError as exc:        # ConfigError, or a synergy file that is not one
        hint = '' if isinstance(exc, ConfigError) else ' (make it with synthesize_gait)'
        print(f'launch_graph: error: {exc}{hint}', file=sys.stderr)
        return 2
    syn = Synergy.load(cfg['synergy_file'])
    if cfg['steps']:
        cfg['duration'] = cfg['steps'] * syn.period / 2      # a step is half a period
    try:
        out = run_folder(cfg['out'])
    except ConfigError as exc:
        print(f'launch_graph: error: {exc}', file=sys.stderr)
        return 2
    bag = out / 'bag' if cfg['bag'] else None
    res = {'status': 1, 'config': cfg}
    try:
        try:
            if cfg['mode'] == 'processes':
                res = run_processes(cfg, bag_path=bag, result_file=out / 'plant_result.json')
            else:
                res = run_composed(cfg, bag_path=bag)
        except KeyboardInterrupt:
            res.update(status=130, reason='interrupted')
            print('launch_graph: interrupted', file=sys.stderr)
            return 130
        except (ValueError, OSError) as exc:     # a node refused its parameters or a file
            res.update(status=2, reason=str(exc))
            print(f'launch_graph: error: {exc}', file=sys.stderr)
            return 2
        except Exception as exc:   # noqa: B902 - whatever it is: one line, and the summary
            res.update(status=1, reason=f'{type(exc).__name__}: {exc}')
            print(f"launch_graph: error: {res['reason']}", file=sys.stderr)
            return 1
        res['config'] = cfg
        if bag is not None and bag.exists() and res['status'] != 130 and res.get('ticks'):
            try:
                summarize(cfg, res, bag, out)
            except Exception as exc:   # noqa: B902 - the run's figures are extras
                res['summary_error'] = f'{type(exc).__name__}: {exc}'
        if res['status'] != 130 and res.get('real_time_factor') and res['status'] == 0:
            print(f"launch_graph: {res['sim_time']:.2f} s walked in {res['wall_s']:.1f} s "
                  f"({res['real_time_factor']:.2f}x real time), fallen = {res['fallen']} -> "
                  f'{out}')
        else:
            why = f": {res['reason']}" if res.get('reason') else ''
            print(f"launch_graph: stopped (status {res['status']}){why} -> {out}")
        return res['status']
    finally:
        write_summary(out, res)


if __name__ == '__main__':
    sys.exit(main())
