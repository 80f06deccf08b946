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

"""The graph file (config/graph.yaml): its keys, their checks, and the node plan it makes.

:func:`load_graph_config` reads and validates the file (an error names the key);
:func:`check_graph` checks what it names (files, the time step, the push, the gait change);
:func:`node_plan` turns it into the nodes to start, the one plan that launch_graph (both
modes) and launch/graph.launch.py start.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..blocks.servo import COMMAND_HOLDS
from ..names import COORDS
from ..params import ConfigError, get, load_yaml

LEG_AND_TRUNK = COORDS   # one function generator and one servo per drive


#: The keys of a graph file (another key, e.g. a misspelt ``durration``, is an error).
GRAPH_KEYS = ('synergy_file', 'mode', 'timing', 'control_period', 'duration', 'feedforward',
              'compensation', 'bandwidth_hz', 'frontal_bandwidth_hz', 'out', 'bag',
              'clock_period', 'push', 'gait_change', 'synergy_library', 'steps',
              'stall_timeout', 'sensor_delay', 'stability_monitor', 'replanner',
              'load_estimate', 'plant_mass_scale', 'servo_bank', 'intra_process',
              'background_nice', 'pipeline', 'command_hold')


#: Wall time (s) without a tick after which a graph that has started counts as hung (the
#: default of ``stall_timeout``).  Before the plant's first tick the limit is STARTUP_S or
#: four stall_timeouts, whichever is longer (18 processes take 10 s to start on 2 busy cores).
STALL_TIMEOUT_S = 30.0


def _unknown_keys(d: dict, allowed, where: str) -> None:
    extra = sorted(str(k) for k in d if k not in allowed)
    if extra:
        raise ConfigError(f'{where}: unknown key(s) {", ".join(extra)} (known: '
                          f'{", ".join(allowed)})')


def load_graph_config(path: str | None) -> dict:
    """Read and validate the graph file; errors name the key."""
    from ..params import default_config_path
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
            'pipeline': get(g, 'pipeline', 'graph', 'bool', default=False),
            'command_hold': get(g, 'command_hold', 'graph', 'str', default='first_order'),
            'load_estimate': get(g, 'load_estimate', 'graph', lo=0.0, hi=10.0, default=0.0),
            'plant_mass_scale': get(g, 'plant_mass_scale', 'graph', lo=0.5, hi=2.0,
                                    default=1.0),
            'stall_timeout': get(g, 'stall_timeout', 'graph', lo=1.0, hi=3600.0,
                                 default=STALL_TIMEOUT_S),
            'stability_monitor': get(g, 'stability_monitor', 'graph', 'bool', default=False),
            'servo_bank': get(g, 'servo_bank', 'graph', 'bool', default=False),
            'intra_process': get(g, 'intra_process', 'graph', 'bool', default=True),
            'background_nice': get(g, 'background_nice', 'graph', 'int', lo=0, hi=19,
                                   default=0),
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
        cfg['replanner'] = _replanner(g)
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
                         ('compensation', ('none', 'gyro', 'transducer', 'auto')),
                         ('command_hold', COMMAND_HOLDS)):
        if cfg[key] not in allowed:
            raise ConfigError(f'{p}: graph.{key}: must be one of {", ".join(allowed)}, '
                              f'got {cfg[key]!r}')
    return cfg


#: The keys of ``graph.replanner`` (the synergy_replanner node's parameters, ranges as its own).
REPLANNER_KEYS = {'library': ('str', None, None), 'threshold': ('float', 0.0, 10.0),
                  'margin_threshold': ('float', 0.0, 10.0), 'window': ('float', 0.01, 1.0),
                  'min_samples': ('int', 2, 10000), 'return_steps': ('int', 1, 100),
                  'hold_steps': ('int', 0, 1000),
                  'lead': ('float', 0.002, 1.0), 'c0': ('float', 0.0, 1e6),
                  'c1': ('float', 0.0, 1e6), 'angles': ('str', None, None)}


def _replanner(g: dict) -> dict | None:
    """Return ``graph.replanner`` checked (None: no replanner); ``library`` is required.

    ``library``: the library's index.json (``synthesize_gait --library``) or a list of
    synergy files; the other keys are the synergy_replanner's parameters (its defaults when
    absent).
    """
    r = g.get('replanner')
    if r is None:
        return None
    rp = 'graph.replanner'
    get(g, 'replanner', 'graph', 'map')
    _unknown_keys(r, tuple(REPLANNER_KEYS), rp)
    lib = r.get('library')
    if isinstance(lib, (list, tuple)):
        if not lib or not all(isinstance(x, str) and x for x in lib):
            raise ConfigError(f'{rp}.library: must be an index file or a list of synergy files')
        lib = ','.join(lib)
    elif not isinstance(lib, str) or not lib.strip():
        raise ConfigError(f'{rp}.library: missing: the index.json of synthesize_gait --library, '
                          'or a list of synergy files')
    out = {'library': lib}
    for k, (kind, lo, hi) in REPLANNER_KEYS.items():
        if k != 'library' and k in r:
            out[k] = get(r, k, rp, kind, lo=lo, hi=hi)
    if out.get('c0') == 0.0 and out.get('c1') == 0.0:
        raise ConfigError(f'{rp}: c0 and c1 must not both be zero (eq. 41)')
    return out


def clock_every(cfg: dict) -> int:
    """Return the plant's ``clock_every``: /clock every ``clock_period`` s (at least every tick).

    Only the program publishers (function generators, load feedforward) read /clock, and they
    need it at their publish period, not every tick: each /clock message costs one callback in
    each of them (nine processes in processes mode).
    """
    return max(1, int(round(cfg['clock_period'] / cfg['control_period'])))


#: The program publishers' default publish_period (programs.PROGRAM_PARAMS), s.
PUBLISH_PERIOD = 0.1


def publish_offsets(cfg: dict, n: int) -> list:
    """Return the ``publish_offset`` (s) of n program publishers, spread over the period.

    Every program publisher would otherwise publish its window on the same /clock message,
    one tick carrying n windows (a burst of about 10 ms in rclpy that a real-time graph pays
    as latency); the offsets put them on different /clock messages (pairs, with the default
    clock_period 0.02 s), without changing any window's content (they start on the grid).
    """
    step = clock_every(cfg) * cfg['control_period']
    slots = max(1, int(PUBLISH_PERIOD / step + 1e-9))
    return [round(((i * slots) // n) * step, 9) for i in range(n)]


def node_plan(cfg: dict) -> list:
    """Return [(module, class name, node name, parameters)] of the graph."""
    # no node needs ROS sim time: the plant stamps every message with its tick, the servos and
    # feedback blocks run on those stamps, and the program publishers on /clock messages
    common = {'synergy_file': cfg['synergy_file'], 'use_sim_time': False}
    library = {'synergy_library': ','.join(cfg.get('synergy_library', []))}
    if cfg.get('replanner'):   # every follower must hold the library's synergies (an index
        # in synergy_library stands for its available files: nodes.programs.library_files)
        library['synergy_library'] = ','.join(list(cfg.get('synergy_library', []))
                                              + [cfg['replanner']['library']])
    servo = {'bandwidth_hz': cfg['bandwidth_hz'],
             'frontal_bandwidth_hz': cfg['frontal_bandwidth_hz']}
    bank = bool(cfg.get('servo_bank'))      # one joint_servo for the 8 drives
    offsets = publish_offsets(cfg, 1 + len(LEG_AND_TRUNK))
    servo_node = {**common, **servo, 'control_period': cfg['control_period'],
                  'use_feedforward': cfg['feedforward'],
                  'use_compensation': cfg['compensation'] != 'none',
                  'sync_compensation': cfg['timing'] == 'lockstep'}
    plan = [('plant_simulator', 'PlantSimulator', 'plant_simulator',
             {**common, 'mode': cfg['timing'],
              'control_period': cfg['control_period'], 'duration': cfg['duration'],
              'clock_every': clock_every(cfg), 'sensor_delay': cfg.get('sensor_delay', 0.0),
              'pipeline': bool(cfg.get('pipeline', False)),
              'command_hold': cfg.get('command_hold', 'first_order'),
              'command_publishers': 1 if bank else len(LEG_AND_TRUNK),
              'mass_scale': cfg.get('plant_mass_scale', 1.0), **servo}),
            ('load_feedforward', 'LoadFeedforward', 'load_feedforward',
             {**common, **servo, **library, 'load_estimate': cfg.get('load_estimate', 0.0),
              'publish_offset': offsets[0]})]
    for j, off in zip(LEG_AND_TRUNK, offsets[1:]):
        plan.append(('function_generator', 'FunctionGenerator', f'fg_{j}',
                     {**common, **library, 'joint': j, 'publish_offset': off}))
        if not bank:
            plan.append(('joint_servo', 'JointServo', f'servo_{j}', {**servo_node, 'joint': j}))
    if bank:
        plan.append(('joint_servo', 'JointServo', 'servo_bank',
                     {**servo_node, 'joints': ','.join(LEG_AND_TRUNK)}))
    # the plant starts once every program publisher hears /clock and every tick reader is in
    plan[0][3]['start_clock_subscribers'] = 1 + len(LEG_AND_TRUNK)
    plan[0][3]['start_push_publishers'] = int(bool(cfg.get('push')))   # the scenario node
    plan[0][3]['start_state_subscribers'] = (1 if bank else len(LEG_AND_TRUNK)) \
        + bool(cfg.get('bag')) \
        + 2 * (cfg['compensation'] != 'none')
    if cfg['compensation'] != 'none':
        plan.append(('transducer_feedback', 'TransducerFeedback', 'transducer_feedback',
                     {**common, **library, 'sync': cfg['timing'] == 'lockstep'}))
        plan.append(('compensator', 'CompensatorNode', 'compensator',
                     {**common, **library, 'mode': cfg['compensation'],
                      'sync': cfg['timing'] == 'lockstep'}))
    if cfg.get('stability_monitor'):
        # an observer: the plant waits for it to subscribe (it then has every tick), never for
        # an answer
        plan[0][3]['start_state_subscribers'] += 1
        plan.append(('stability_monitor', 'StabilityMonitor', 'stability_monitor',
                     {**common, **library, 'sync': cfg['timing'] == 'lockstep'}))
    if cfg.get('replanner'):
        # an observer: it reads every tick (the plant starts once it is matched) and sends
        # gait commands ahead of their stamps; the plant never waits for it
        plan[0][3]['start_state_subscribers'] += 1
        plan.append(('synergy_replanner', 'SynergyReplanner', 'synergy_replanner',
                     {**common, **cfg['replanner'],
                      'synergy_library': ','.join(cfg.get('synergy_library', []))}))
    return plan


#: The nodes that subscribe ``gait_command`` (the scenario waits for all of them).
GAIT_FOLLOWERS = ('function_generator', 'load_feedforward', 'transducer_feedback',
                  'compensator', 'stability_monitor', 'synergy_replanner')


def check_graph(cfg: dict) -> None:
    """Check what the graph file names: files, the time step, the push, the gait change.

    Raises ValueError (ConfigError) naming the key: a synergy file that is missing, corrupt
    or holds NaN (nodes.common.load_synergy), a control_period that is no multiple of the
    model time step, a push on a body the model lacks or beyond ``limits.max_push_force``, a
    gait change to an (S, T) that no synergy of the library has, a replanner library that
    cannot be read or does not cover the nominal (S, T).
    """
    import mujoco

    from ..plant.model import BipedModel
    from ..nodes.common import load_synergy
    from ..params import load_limits
    syns = [load_synergy(cfg['synergy_file'])] + [load_synergy(p)
                                                  for p in cfg['synergy_library']]
    bm = BipedModel()
    for key, syn in zip(['synergy_file'] + ['synergy_library'] * len(syns[1:]), syns):
        try:
            syn.check_biped(bm.params, 'config/biped.yaml')
        except ValueError as exc:
            raise ConfigError(f'graph.{key}: {exc}') from None
    ts = float(bm.model.opt.timestep)
    ratio = cfg['control_period'] / ts
    if round(ratio) < 1 or abs(ratio - round(ratio)) > 1e-6:
        raise ConfigError(f"graph.control_period: {cfg['control_period']} s must be an "
                          f'integer multiple of the model timestep {ts} s')
    ratio = cfg.get('sensor_delay', 0.0) / ts
    if abs(ratio - round(ratio)) > 1e-6:
        raise ConfigError(f"graph.sensor_delay: {cfg['sensor_delay']} s must be an integer "
                          f'multiple of the model timestep {ts} s')
    if cfg.get('pipeline') and cfg.get('sensor_delay', 0.0) < cfg['control_period'] - 1e-12:
        raise ConfigError(f"graph.pipeline needs graph.sensor_delay >= control_period "
                          f"({cfg['control_period']:g} s), got {cfg.get('sensor_delay', 0.0):g} "
                          's: the readings of tick k+1 must exist at tick k')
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
    if cfg.get('replanner'):
        _check_replanner(cfg, syns[0], bm, load_synergy)


def _check_replanner(cfg: dict, nominal, bm, load_synergy) -> None:
    """Check ``graph.replanner``: a readable library for this biped that covers the nominal."""
    from ..synthesis.replanning import SynergyLibrary
    spec = cfg['replanner']['library']
    try:
        lib = SynergyLibrary.from_index(spec) if spec.endswith('.json') else \
            SynergyLibrary.from_files(spec.split(','))
        cov = lib.coverage()
        for q in lib.points:
            if q.available:
                load_synergy(str(q.path)).check_biped(bm.params, 'config/biped.yaml')
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ConfigError(f'graph.replanner.library: {exc}') from None
    p0 = (float(nominal.meta['S']), float(nominal.meta['T']))
    if not cov.contains(p0):
        raise ConfigError(f'graph.replanner.library: the nominal S = {p0[0]:g}, T = {p0[1]:g} '
                          f'lies outside its coverage (S {cov.S_range[0]:g}..'
                          f'{cov.S_range[1]:g}, T {cov.T_range[0]:g}..{cov.T_range[1]:g})')
