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

Composed mode: every node in this process under one executor (rclpy's EventsExecutor when
available: about six times cheaper per callback than SingleThreadedExecutor on this machine,
docs/architecture.md).  Processes mode: one child process per node (``python -m
biped_control.nodes.<node> --ros-args -p ...``), all ended cleanly on Ctrl-C or when one dies
(the launcher says which).  The run folder gets ``summary.json`` (and, with ``bag: true``, a
rosbag2 MCAP of the topics).  No dependency on ros2 launch.
"""

from __future__ import annotations

import argparse
import json
import math
import os
from pathlib import Path
import signal
import subprocess
import sys
import time

import numpy as np

from .model import COORDS
from .params import ConfigError, get, load_yaml
from .synergy import Synergy

LEG_AND_TRUNK = COORDS   # one function generator and one servo per drive


def load_graph_config(path: str | None) -> dict:
    """Read and validate the graph file; errors name the key."""
    from .params import default_config_path
    p = Path(path) if path else default_config_path('graph.yaml')
    data = load_yaml(p)
    try:
        g = get(data, 'graph', '', 'map')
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
            'clock_every': get(g, 'clock_every', 'graph', 'int', lo=1, hi=1000, default=1),
            'push': None,
            'gait_change': None,
            'synergy_library': [str(x) for x in get(g, 'synergy_library', 'graph', 'list',
                                                    default=[])],
        }
        change = g.get('gait_change')
        if change is not None:
            gp = 'graph.gait_change'
            cfg['gait_change'] = {'t': get(change, 't', gp, lo=0.0, hi=1e6),
                                  'S': get(change, 'S', gp, lo=0.0, lo_open=True, hi=5.0),
                                  'T': get(change, 'T', gp, lo=0.0, lo_open=True, hi=20.0)}
        steps = get(g, 'steps', 'graph', 'int', lo=0, hi=100000, default=0)
        cfg['steps'] = steps
        push = g.get('push')
        if push is not None:
            pp = 'graph.push'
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


def node_plan(cfg: dict) -> list:
    """Return [(module, class name, node name, parameters)] of the graph."""
    common = {'synergy_file': cfg['synergy_file'], 'use_sim_time': True}
    library = {'synergy_library': ','.join(cfg.get('synergy_library', []))}
    servo = {'bandwidth_hz': cfg['bandwidth_hz'],
             'frontal_bandwidth_hz': cfg['frontal_bandwidth_hz']}
    plan = [('plant_simulator', 'PlantSimulator', 'plant_simulator',
             {**common, 'use_sim_time': False, 'mode': cfg['timing'],
              'control_period': cfg['control_period'], 'duration': cfg['duration'],
              'clock_every': cfg['clock_every']}),
            ('load_feedforward', 'LoadFeedforward', 'load_feedforward',
             {**common, **servo, **library})]
    for j in LEG_AND_TRUNK:
        plan.append(('function_generator', 'FunctionGenerator', f'fg_{j}',
                     {**common, **library, 'joint': j}))
        plan.append(('joint_servo', 'JointServo', f'servo_{j}',      # servos run on stamps
                     {**common, **servo, 'use_sim_time': False, 'joint': j,
                      'control_period': cfg['control_period'],
                      'use_feedforward': cfg['feedforward'],
                      'use_compensation': cfg['compensation'] != 'none'}))
    if cfg['compensation'] != 'none':
        plan.append(('transducer_feedback', 'TransducerFeedback', 'transducer_feedback',
                     {**common, 'use_sim_time': False}))
        plan.append(('compensator', 'CompensatorNode', 'compensator',
                     {**common, 'use_sim_time': False, 'mode': cfg['compensation']}))
    return plan


def _ros_value(v) -> str:
    if isinstance(v, bool):
        return 'true' if v else 'false'
    return str(v)


def run_processes(cfg: dict, log=print) -> int:
    """Start one process per node; stop all on Ctrl-C or when one dies; return the status."""
    procs = []
    env = dict(os.environ)
    try:
        for mod, _, name, params in node_plan(cfg):
            if mod == 'plant_simulator':
                params = {**params, 'exit_when_done': True}
            cmd = [sys.executable, '-m', f'biped_control.nodes.{mod}', '--ros-args',
                   '-r', f'__node:={name}']
            for k, v in params.items():
                cmd += ['-p', f'{k}:={_ros_value(v)}']
            procs.append((name, subprocess.Popen(cmd, env=env)))
        log(f'launch_graph: {len(procs)} processes started')
        t0 = time.monotonic()
        limit = cfg['duration'] * 50 + 60 if cfg['duration'] else math.inf
        while time.monotonic() - t0 < limit:
            for name, p in procs:
                rc = p.poll()
                if rc is not None:
                    if name == 'plant_simulator' and rc in (0, 3):
                        log('launch_graph: the plant reached the end of the scenario'
                            + (' (fallen)' if rc == 3 else ''))
                        return 0 if rc == 0 else 1
                    log(f'launch_graph: {name} died (exit status {rc}); stopping the rest')
                    return 1
            time.sleep(0.2)
        return 0
    except KeyboardInterrupt:
        log('launch_graph: interrupted; stopping every node')
        return 130
    finally:
        for _, p in procs:
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        deadline = time.monotonic() + 5.0
        for _, p in procs:
            try:
                p.wait(max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                p.kill()


def make_recorder(context_kwargs: dict, bag_path: Path):
    """Return a node that writes every RECORDED topic, raw, to an MCAP bag on sim time."""
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    import importlib

    from .nodes.common import QOS_CONTROL
    from .recording import BagWriter, RECORDED

    node = Node('recorder', parameter_overrides=[Parameter('use_sim_time', value=True)],
                **context_kwargs)
    node.bag = BagWriter(bag_path)
    for topic, ty in RECORDED.items():
        def cb(data, topic=topic):
            node.bag.write(topic, node.get_clock().now().nanoseconds, data)
        pkg, _, name = ty.split('/')
        msg_type = getattr(importlib.import_module(f'{pkg}.msg'), name)
        node.create_subscription(msg_type, topic, cb, QOS_CONTROL, raw=True)
    return node


def run_composed(cfg: dict, log=print, bag_path: Path | None = None) -> dict:
    """Run every node in this process under one executor until the plant's duration."""
    import importlib

    import rclpy
    from rclpy.parameter import Parameter
    try:
        from rclpy.experimental import EventsExecutor as Executor
    except ImportError:                                  # pragma: no cover - older rclpy
        from rclpy.executors import SingleThreadedExecutor as Executor
    rclpy.init()
    nodes = []
    try:
        for mod, cls, name, params in node_plan(cfg):
            k = getattr(importlib.import_module(f'biped_control.nodes.{mod}'), cls)
            over = [Parameter(n, value=v) for n, v in params.items()]
            remap = ['--ros-args', '-r', f'__node:={name}']
            nodes.append(k(parameter_overrides=over, cli_args=remap))
        plant = nodes[0]
        recorder = make_recorder({}, bag_path) if bag_path is not None else None
        if recorder is not None:
            nodes.append(recorder)
        ex = Executor()
        for n in nodes:
            ex.add_node(n)
        from geometry_msgs.msg import Vector3Stamped, WrenchStamped

        from .nodes.common import QOS_CONTROL
        pusher = rclpy.create_node('scenario')
        nodes.append(pusher)
        ex.add_node(pusher)
        push_pub = pusher.create_publisher(WrenchStamped, 'push', QOS_CONTROL)
        gait_pub = pusher.create_publisher(Vector3Stamped, 'gait_command', QOS_CONTROL)
        changed = False
        t_wall = time.perf_counter()
        last = t_wall
        pushed = False
        while rclpy.ok() and not plant.finished:
            ex.spin_once(timeout_sec=0.1)
            gc = cfg.get('gait_change')
            if gc and not changed and plant.sim_time >= gc['t']:
                v = Vector3Stamped()
                v.header.stamp = plant._stamp()
                v.vector.x, v.vector.y = gc['S'], gc['T']
                gait_pub.publish(v)
                changed = True
                log(f"  gait command S = {gc['S']:g}, T = {gc['T']:g} at t = "
                    f'{plant.sim_time:.3f} s')
            if cfg.get('push') and not pushed and plant.sim_time >= cfg['push']['t']:
                w = WrenchStamped()
                w.header.frame_id = cfg['push']['body']
                w.wrench.force.x, w.wrench.force.y, w.wrench.force.z = cfg['push']['force']
                push_pub.publish(w)
                pushed = True
                log(f"  push {cfg['push']['force']} N on {cfg['push']['body']} at "
                    f't = {plant.sim_time:.3f} s')
            now = time.perf_counter()
            if now - last > 2.0:
                last = now
                log(f'  t = {plant.sim_time:.2f} s sim, {plant.tick} ticks, '
                    f'{plant.sim_time / (now - t_wall):.2f}x real time')
        wall = time.perf_counter() - t_wall
        return {'ticks': plant.tick, 'sim_time': plant.sim_time, 'wall_s': wall,
                'real_time_factor': plant.sim_time / wall if wall > 0 else None,
                'fallen': bool(plant.fell), 'mode': 'composed', 'timing': cfg['timing'],
                'tick_latency_s': plant.latency_percentiles(),
                'switch_times': {n.get_name(): n.switch_time for n in nodes
                                 if getattr(n, 'switch_time', None) is not None},
                'executor': Executor.__name__}
    finally:
        for n in nodes:
            if hasattr(n, 'bag'):
                n.bag.close()
            n.destroy_node()
        rclpy.try_shutdown()


def reference_program(cfg: dict, res: dict):
    """Return the program the run should have followed: the synergy, or its schedule."""
    syn = Synergy.load(cfg['synergy_file'])
    gc = cfg.get('gait_change')
    if not gc or not res.get('switch_times'):
        return syn
    from .schedule import GaitSchedule
    sch = GaitSchedule(syn, 0.0)
    new = [s for s in (Synergy.load(p) for p in cfg['synergy_library'])
           if abs(s.meta['S'] - gc['S']) < 1e-6 and abs(s.meta['T'] - gc['T']) < 1e-6]
    t_switch = next(iter(res['switch_times'].values()))
    sch.request(t_switch - 1e-6, new[0])
    return sch


def main(argv=None) -> int:
    """Run the graph; exit 0 when the scenario ran to its end upright, else non-zero."""
    ap = argparse.ArgumentParser(prog='launch_graph', description=__doc__.splitlines()[0])
    ap.add_argument('--config', default=None, help='graph file (default config/graph.yaml)')
    ap.add_argument('--mode', choices=('composed', 'processes'), default=None)
    ap.add_argument('--duration', type=float, default=None, help='sim seconds to walk')
    a = ap.parse_args(argv)
    try:
        cfg = load_graph_config(a.config)
    except ConfigError as exc:
        print(f'launch_graph: error: {exc}', file=sys.stderr)
        return 2
    if a.mode:
        cfg['mode'] = a.mode
    if a.duration is not None:
        cfg['duration'] = a.duration
    try:
        syn = Synergy.load(cfg['synergy_file'])
    except ValueError as exc:
        print(f'launch_graph: error: {exc} (make it with synthesize_gait)', file=sys.stderr)
        return 2
    if cfg['steps']:
        cfg['duration'] = cfg['steps'] * syn.period / 2      # a step is half a period
    out = Path(cfg['out']) / time.strftime('%Y%m%d-%H%M%S')
    out.mkdir(parents=True, exist_ok=True)
    if cfg['mode'] == 'processes':
        status = run_processes(cfg)
        (out / 'summary.json').write_text(json.dumps({'mode': 'processes', 'status': status,
                                                      'config': cfg}, indent=2))
        return status
    bag = out / 'bag' if cfg['bag'] else None
    res = run_composed(cfg, bag_path=bag)
    res['config'] = cfg
    if bag is not None:
        from .recording import read_run, run_plots, tracking
        syn = reference_program(cfg, res)
        run = read_run(bag)
        if len(run['t']):
            res['rms_joint_error_deg'] = dict(zip(COORDS, tracking(run, syn)['rms_deg'].tolist()))
            run_plots(run, Synergy.load(cfg['synergy_file']), out)
            from .model import BipedModel
            from .recording import measured_zmp, zmp_plot
            bm = BipedModel()
            zmp_plot(run, syn, bm, out)
            z = measured_zmp(run, bm)
            res['ticks_with_a_foot_on_an_edge'] = float(np.mean(
                [not (lo[:3].all() or lo[3:].all()) for lo in z['loaded']]))
    (out / 'summary.json').write_text(json.dumps(res, indent=2, default=float))
    print(f"launch_graph: {res['sim_time']:.2f} s walked in {res['wall_s']:.1f} s "
          f"({res['real_time_factor']:.2f}x real time), fallen = {res['fallen']} -> {out}")
    return 1 if res['fallen'] else 0


if __name__ == '__main__':
    sys.exit(main())
