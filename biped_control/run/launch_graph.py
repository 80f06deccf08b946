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
import subprocess
import sys
import time

from .graph_config import check_graph, load_graph_config, node_plan, STALL_TIMEOUT_S
from ..names import COORDS
from ..params import ConfigError
from .summary import run_folder, summarize, write_summary
from ..synergy_file import Synergy

#: Wall time (s) the graph may take to its plant's first tick (or four stall_timeouts, if
#: longer): 18 processes take 10 s to start on 2 busy cores.
STARTUP_S = 60.0
#: In processes mode the synergy_replanner writes its record here, beside the plant's result.
REPLANNER_RESULT = 'replanner_result.json'


def _ros_value(v) -> str:
    """Return ``v`` as the YAML value of a ``-p name:=value`` override."""
    if isinstance(v, bool):
        return 'true' if v else 'false'
    if v == '':
        return "''"
    return str(v)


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


#: The processes that work ahead of the tick: the program publishers' windows reach past the
#: next /clock, so they can wait for a core; the control chain (plant, servos, transducer
#: block, compensator) cannot (graph key ``background_nice``).
AHEAD_OF_THE_TICK = ('function_generator', 'load_feedforward')
#: The feedback blocks, which in real time the servos do not wait for (they take the newest
#: compensating moment): niceness +n/2 there, so that the plant and the servos, the one path
#: a command must take within the tick, get the cores first (``background_nice``).
BESIDE_THE_TICK = ('transducer_feedback', 'compensator')


def niceness(mod: str, cfg: dict) -> int:
    """Return the niceness the node module ``mod`` runs at in processes mode (``cfg``'s graph).

    ``background_nice`` n for :data:`AHEAD_OF_THE_TICK`, n/2 for :data:`BESIDE_THE_TICK` in
    real time, 0 for the others.
    """
    nice = int(cfg.get('background_nice', 0))
    if mod in AHEAD_OF_THE_TICK:
        return nice
    return nice // 2 if mod in BESIDE_THE_TICK and cfg['timing'] == 'realtime' else 0


def run_processes(cfg: dict, log=print, bag_path: Path | None = None,
                  result_file: Path | None = None, lower_self: bool = False) -> dict:
    """Start one process per node; stop all on Ctrl-C or when one dies; return the result.

    The launcher itself runs the scenario node (and the recorder, with ``bag_path``); the plant
    writes its tick count, sim and wall time to ``result_file`` when it reaches the duration,
    the synergy_replanner (if any) its record to :data:`REPLANNER_RESULT` beside it when it
    ends (the result's ``replanner``, as in composed mode).
    ``status`` in the result: 0 upright at the end, 1 fallen or a node died, 130 interrupted.
    With ``background_nice`` n > 0 the processes of :data:`AHEAD_OF_THE_TICK` run at niceness
    +n, in real time those of :data:`BESIDE_THE_TICK` at +n/2 (:func:`niceness`), and, with
    ``lower_self`` (the command line's case: an unprivileged process cannot raise its
    priority again, so a caller that goes on keeps its own), the launcher too, at
    +n/2 once every node has started (its scenario stamps its events ahead, its recorder only
    listens), so that on a loaded machine the control chain gets the cores first.
    """
    import rclpy
    from rclpy.executors import ExternalShutdownException

    from ..nodes.common import make_executor
    rep_file = None if result_file is None else Path(result_file).with_name(REPLANNER_RESULT)
    if rep_file is not None:
        rep_file.unlink(missing_ok=True)          # not an earlier run's record
    from ..nodes.plant_simulator import INTERFERENCE_STATUS, UNSTABLE_STATUS
    from ..nodes.recorder import make_recorder
    from ..nodes.scenario import make_scenario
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

        nice = int(cfg.get('background_nice', 0))

        def start(mod, name, params):
            cmd = [sys.executable, '-m', f'biped_control.nodes.{mod}', '--ros-args',
                   '-r', f'__node:={name}']
            for k, v in params.items():
                cmd += ['-p', f'{k}:={_ros_value(v)}']
            later = niceness(mod, cfg)

            def before_exec():
                _die_with_parent()
                if later:
                    os.nice(later)
            procs.append((name, subprocess.Popen(cmd, env=env, start_new_session=True,
                                                 preexec_fn=before_exec)))

        for mod, _, name, params in plan[1:]:
            if mod == 'synergy_replanner' and rep_file is not None:
                params = {**params, 'result_file': str(rep_file)}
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
        if lower_self and nice // 2:
            os.nice(nice // 2)          # after the children: the plant must not inherit it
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
                    _drain(ex, DRAIN_S)           # its last ticks, still on the way to the bag
                    res['status'] = 0 if rc == 0 else 1
                    if rc == 3:
                        res['reason'] = 'the biped fell'
                elif name == 'plant_simulator' and rc == UNSTABLE_STATUS:
                    res['reason'] = 'the simulation became unstable (see the plant\'s result)'
                    log(f"launch_graph: {res['reason']}; stopping the rest")
                elif name == 'plant_simulator' and rc == INTERFERENCE_STATUS:
                    res['reason'] = 'joint_commands had a publisher too many (see the result)'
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
                if plant.get('unstable') or plant.get('interference'):
                    res['reason'] = plant['unstable'] or plant['interference']
            except (OSError, ValueError) as exc:
                res['reason'] = f"{res.get('reason', '')}; unreadable plant result ({exc})"
        if rep_file is not None and rep_file.exists():
            try:                          # what the replanner did (composed: its record)
                res['replanner'] = json.loads(rep_file.read_text())
            except (OSError, ValueError) as exc:
                res['reason'] = f"{res.get('reason', '')}; unreadable replanner result ({exc})"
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


#: s of wall time the launcher keeps spinning after the plant has ended in processes mode, so
#: that the plant's last messages, still in the DDS queues, reach the recorder.
DRAIN_S = 0.3


def _drain(ex, seconds: float) -> None:
    """Spin ``ex`` for ``seconds`` of wall time (the messages already sent are taken)."""
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        ex.spin_once(timeout_sec=0.02)


def run_composed(cfg: dict, log=print, bag_path: Path | None = None) -> dict:
    """Run every node in this process under one executor until the plant's duration.

    The recorder runs, and the plant waits for its subscription before the first tick, when
    ``bag_path`` is given (whatever ``cfg['bag']`` says: without a path there is no bag).
    """
    import importlib

    import rclpy
    from rclpy.clock import Clock, ClockType
    from rclpy.executors import ExternalShutdownException
    from rclpy.parameter import Parameter
    from rclpy.task import Future

    from ..nodes import intra_process
    from ..nodes.common import make_executor, spin_until
    from ..nodes.recorder import make_recorder
    from ..nodes.scenario import make_scenario
    cfg = {**cfg, 'bag': bag_path is not None}     # the plan counts the recorder's subscription
    rclpy.init()
    context = rclpy.get_default_context()
    hub = intra_process.enable(context) if cfg.get('intra_process', True) else None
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
               'executor': type(ex).__name__,
               'intra_process_deliveries': None if hub is None else hub.delivered,
               'recorder_write_errors': next((n.write_errors for n in nodes
                                              if hasattr(n, 'bag')), None)}
        replanned = [n.record() for n in nodes if hasattr(n, 'record')]
        if replanned:                 # the synergy_replanner's decisions and commands
            res['replanner'] = replanned[0]
        if interrupted:
            res.update(status=130, reason='interrupted')
        elif stop.result() != 'done':
            res.update(status=1, reason=stop.result())
            log(f'launch_graph: {stop.result()}')
        elif plant.unstable or plant.interference:
            res.update(status=1, reason=plant.unstable or plant.interference)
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
        intra_process.disable(context)
        rclpy.try_shutdown()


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
                res = run_processes(cfg, bag_path=bag, result_file=out / 'plant_result.json',
                                    lower_self=True)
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
