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

"""Benchmark: real-time factor of the lock-step graph, composed and per process, and the floor.

For each control rate the same scenario (the default graph file: the level gait and the whole
Fig. 18 -- function generators, load feedforward, servos, plant, the transducer block and the
compensator, and the recorder writing the bag; `--seconds` of sim time) runs, all in one run
of this script,

* composed: every node in this process under one EventsExecutor (launch_graph.run_composed),
  the per-tick topics passed within the process (graph key ``intra_process``, the default);
* composed over DDS: the same with ``intra_process: false`` (every message through DDS);
* processes: one process per node, the launcher's own process holding only the scenario node
  (launch_graph.run_processes; the plant reports its stepping wall time in a result file);
* floor: the same loop in one Python process without ROS (biped_control.run.control_loop.run,
  with the same compensation path; nothing recorded),

`--repeat` times each (the real-time factor counts the plant's stepping wall time, from its
first step to the end; process start-up is not in it).  Then the tick latency in real-time
mode, composed.  Usage:

    python bench/bench_graph.py [--rates 200 250 500 1000] [--seconds 4] [--repeat 3]
                                [--compensation none] [--no-bag]
"""

import argparse
import json
import os
from pathlib import Path
import sys
import tempfile
import time

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

# a DDS domain of its own and localhost discovery, before rclpy is imported
os.environ.setdefault('ROS_DOMAIN_ID', str(1 + os.getpid() % 101))
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')

from biped_control.run import control_loop  # noqa: E402
from biped_control.run.graph_config import load_graph_config  # noqa: E402
from biped_control.run.launch_graph import run_composed, run_processes  # noqa: E402
from biped_control.synthesis.synergy import Synergy  # noqa: E402


#: The table's columns (each a list of runs per rate).
COLUMNS = ('composed', 'composed_dds', 'processes', 'floor')

#: What every run of the graph sets beyond the default graph file (main's options).
GRAPH = {'compensation': load_graph_config(None)['compensation'], 'bag': True}


def _cfg(synergy: str, hz: float, seconds: float, **kw) -> dict:
    cfg = load_graph_config(None)
    cfg.update(synergy_file=synergy, control_period=1.0 / hz, duration=seconds,
               push=None, gait_change=None, **{**GRAPH, **kw})
    return cfg


def composed(synergy: str, hz: float, seconds: float, **kw) -> dict:
    """Return the composed graph's result for one run."""
    with tempfile.TemporaryDirectory() as d:
        return run_composed(_cfg(synergy, hz, seconds, **kw), log=lambda *a: None,
                            bag_path=Path(d) / 'bag' if GRAPH['bag'] else None)


def processes(synergy: str, hz: float, seconds: float) -> dict:
    """Return the one-process-per-node graph's result for one run."""
    with tempfile.TemporaryDirectory() as d:
        res = run_processes(_cfg(synergy, hz, seconds, mode='processes'), log=lambda *a: None,
                            bag_path=Path(d) / 'bag' if GRAPH['bag'] else None,
                            result_file=Path(d) / 'plant.json')
    if res.get('status') != 0 and res.get('real_time_factor') is None:
        raise RuntimeError(f'processes run failed: {res}')
    return res


def floor(syn: Synergy, hz: float, seconds: float) -> dict:
    """Return the in-process loop's result (no ROS) for one run."""
    t0 = time.perf_counter()
    out = control_loop.run(syn, seconds, control_dt=1.0 / hz, compensation=GRAPH['compensation'])
    return {'real_time_factor': seconds / (time.perf_counter() - t0),
            'fallen': bool(out['fallen'])}


def _cell(runs: list) -> str:
    rtf = sorted(r['real_time_factor'] for r in runs)
    fell = ' (fell)' if any(r['fallen'] for r in runs) else ''
    mid = rtf[len(rtf) // 2]
    return f'{mid:.2f}x [{rtf[0]:.2f}-{rtf[-1]:.2f}]{fell}'


def main(argv=None):
    """Run the benchmark; write JSON and a Markdown table."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--synergy', default='out/synergy/level/synergy.npz')
    ap.add_argument('--rates', type=float, nargs='+', default=[200.0, 250.0, 500.0, 1000.0])
    ap.add_argument('--seconds', type=float, default=4.0)
    ap.add_argument('--repeat', type=int, default=3)
    ap.add_argument('--out', type=Path, default=Path('docs/bench'))
    ap.add_argument('--compensation', default=GRAPH['compensation'],
                    choices=['none', 'gyro', 'transducer', 'auto'])
    ap.add_argument('--no-bag', action='store_true', help='without the recorder')
    a = ap.parse_args(argv)
    GRAPH.update(compensation=a.compensation, bag=not a.no_bag)
    syn = Synergy.load(a.synergy)
    rows = []
    for hz in a.rates:
        row = {'rate_hz': hz, 'composed': [], 'composed_dds': [], 'processes': [], 'floor': []}
        for _ in range(a.repeat):
            row['composed'].append(composed(a.synergy, hz, a.seconds))
            row['composed_dds'].append(composed(a.synergy, hz, a.seconds, intra_process=False))
            row['processes'].append(processes(a.synergy, hz, a.seconds))
            row['floor'].append(floor(syn, hz, a.seconds))
        rows.append(row)
        print(hz, {k: _cell(row[k]) for k in COLUMNS}, flush=True)
    lat = {}
    for hz in a.rates:
        res = composed(a.synergy, hz, a.seconds, timing='realtime')
        lat[hz] = {**res['tick_latency_s'], 'fallen': res['fallen'],
                   'rtf': res['real_time_factor']}
        print(hz, lat[hz], flush=True)
    keep = ('real_time_factor', 'fallen', 'ticks', 'wall_s', 'tick_latency_s')
    a.out.mkdir(parents=True, exist_ok=True)
    (a.out / 'graph_rtf.json').write_text(json.dumps({
        'date': time.strftime('%Y-%m-%d %H:%M:%S'), 'seconds': a.seconds, 'repeat': a.repeat,
        'compensation': GRAPH['compensation'], 'recorder': GRAPH['bag'],
        'clock_period': load_graph_config(None)['clock_period'],
        'rows': [{'rate_hz': r['rate_hz'],
                  **{k: [{f: x.get(f) for f in keep} for x in r[k]]
                     for k in COLUMNS}} for r in rows],
        'realtime_latency': {str(k): v for k, v in lat.items()}}, indent=2))
    lines = ['| control rate | composed (one process, EventsExecutor) | composed over DDS '
             '| one process per node | one process, no ROS (floor) |', '|---|---|---|---|---|']
    for r in rows:
        lines.append(f"| {r['rate_hz']:.0f} Hz | "
                     + ' | '.join(_cell(r[k]) for k in COLUMNS) + ' |')
    lines += ['', f'median [min-max] of {a.repeat} runs of {a.seconds:g} s each; compensation '
              f"{GRAPH['compensation']}, recorder {'on' if GRAPH['bag'] else 'off'}", '',
              '| real time at | tick latency p50 | p99 | ticks measured | fell |',
              '|---|---|---|---|---|']
    for hz, v in lat.items():
        p50 = f"{v['p50'] * 1e3:.2f} ms" if v['p50'] is not None else '-'
        p99 = f"{v['p99'] * 1e3:.2f} ms" if v['p99'] is not None else '-'
        lines.append(f"| {hz:.0f} Hz | {p50} | {p99} | {v['ticks']} | {v['fallen']} |")
    (a.out / 'graph_rtf.md').write_text('\n'.join(lines) + '\n')
    print('\n'.join(lines))


if __name__ == '__main__':
    main()
