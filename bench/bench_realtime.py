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

"""Benchmark: the shipped graph in real time, run after run (issue 8's real-time must-hold).

Each run is ``python -m biped_control.run.launch_graph`` on config/graph.yaml with ``timing:
realtime`` and the case's mode, control period, servo_bank and duration (the rest as shipped:
the whole Fig. 18 with the transducer block and the compensator, the recorder writing the
bag).  In real time the plant is the world: its time follows the wall clock, and when the
executor comes late it steps every tick that was due on the commands it has
(plant_simulator's ``overrun_ticks``).  A run counts as upright when the biped has not fallen
at the end.  Per case: runs upright, the real-time factor, the share of ticks stepped without
being published, the share of ticks stepped before the command of some drive had arrived (the
plant then holds the newest: ``command_hold``), the tick latency p99 (joint_states out to the
last command in).  Run on an idle machine; writes docs/bench/realtime.md (or --out).  Usage
(about 35 min):

    python bench/bench_realtime.py [--seconds 60] [--runs 10] [--process-runs 3]
        [--compensation none|gyro|transducer|auto] [--case processes-bank ...]
        [--pipeline] [--command-hold first_order|zero_order] [--out FILE]
"""

import argparse
import json
from pathlib import Path
import subprocess
import sys
import tempfile

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
#: The cases' names for --case, in the table's order.
CASES = ('composed-bank', 'processes-bank', 'composed-drive', 'processes-drive')


def run_once(folder: Path, seconds: float, mode: str, period: float, bank: bool,
             compensation: str | None = None, pipeline: bool = False,
             command_hold: str | None = None) -> dict:
    """Run the graph once in real time; return its summary.json.

    ``pipeline``: with ``sensor_delay`` one control period and ``pipeline: true``;
    ``command_hold`` instead of config/graph.yaml's.
    """
    g = yaml.safe_load((ROOT / 'config' / 'graph.yaml').read_text())
    out = folder / f'{mode}-{period:g}-{bank}'
    g['graph'].update(timing='realtime', mode=mode, control_period=period, duration=seconds,
                      servo_bank=bank, out=str(out))
    if pipeline:
        g['graph'].update(sensor_delay=period, pipeline=True)
    if command_hold is not None:
        g['graph']['command_hold'] = command_hold
    if compensation is not None:
        g['graph']['compensation'] = compensation
    cfg = folder / 'graph.yaml'
    cfg.write_text(yaml.safe_dump(g))
    subprocess.run([sys.executable, '-m', 'biped_control.run.launch_graph', '--config',
                    str(cfg)], cwd=ROOT, capture_output=True, text=True, timeout=30 * seconds)
    runs = sorted(out.glob('*/summary.json'))
    return json.loads(runs[-1].read_text()) if runs else {'fallen': True, 'status': 'no run'}


def main() -> None:
    """Run the cases, write the table."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--seconds', type=float, default=60.0)
    ap.add_argument('--runs', type=int, default=10)
    ap.add_argument('--process-runs', type=int, default=3)
    ap.add_argument('--compensation', default=None,
                    choices=['none', 'gyro', 'transducer', 'auto'],
                    help="the compensator's path instead of config/graph.yaml's")
    ap.add_argument('--case', action='append', choices=CASES,
                    help='run only this case (repeatable; default: all four)')
    ap.add_argument('--pipeline', action='store_true',
                    help='sensor_delay of one control period and pipeline: true (the plant '
                    'publishes tick k+1 at tick k: two periods for a command to arrive)')
    ap.add_argument('--command-hold', default=None, choices=['first_order', 'zero_order'],
                    help="the plant's hold of a late demand instead of config/graph.yaml's")
    ap.add_argument('--out', default='docs/bench/realtime.md')
    args = ap.parse_args()
    comp = args.compensation
    cases = [('composed, 500 Hz, servo bank (shipped)', 'composed', 0.002, True, args.runs),
             ('processes, 250 Hz, servo bank (shipped)', 'processes', 0.004, True,
              args.process_runs),
             ('composed, 500 Hz, one servo per drive', 'composed', 0.002, False,
              args.process_runs),
             ('processes, 250 Hz, one servo per drive', 'processes', 0.004, False,
              args.process_runs)]
    if args.case:
        cases = [c for c, key in zip(cases, CASES) if key in args.case]
    lines = ['# The shipped graph in real time (issue 8)', '',
             f'`python bench/bench_realtime.py --seconds {args.seconds:g} --runs {args.runs} '
             f'--process-runs {args.process_runs}'
             + (f' --compensation {comp}' if comp else '')
             + ''.join(f' --case {c}' for c in args.case or ())
             + (' --pipeline' if args.pipeline else '')
             + (f' --command-hold {args.command_hold}' if args.command_hold else '')
             + '`: config/graph.yaml with `timing: realtime`, '
             f'{args.seconds:g} s per run, the whole Fig. 18 and the recorder. The plant follows '
             'the wall clock (it steps the ticks that were due when the executor comes late: '
             'overrun). Run on an idle machine (2 cores).', '',
             '| case | upright | real-time factor | ticks overrun | ticks with a late command '
             '| tick latency p99 ms |',
             '|---|---|---|---|---|---|']
    with tempfile.TemporaryDirectory() as tmp:
        for name, mode, period, bank, n in cases:
            if n == 0:
                continue
            if comp is not None:
                name = name.replace('(shipped)', f'(compensation: {comp})')
            if args.pipeline:
                name = name.replace('(shipped)', '(pipeline)')
            if args.command_hold:
                name = name.replace('(shipped)', f'(command_hold: {args.command_hold})')
            res = [run_once(Path(tmp), args.seconds, mode, period, bank, comp, args.pipeline,
                            args.command_hold) for _ in range(n)]
            up = sum(not r.get('fallen', True) and r.get('sim_time', 0) >= args.seconds - 1e-6
                     for r in res)
            rtf = [r['real_time_factor'] for r in res if r.get('real_time_factor')]
            over = [r.get('overrun_ticks', 0) / max(1, r.get('ticks', 1)) for r in res]
            late = [r['late_command_ticks'] / max(1, r.get('ticks', 1)) for r in res
                    if 'late_command_ticks' in r]
            p99 = [1000 * r['tick_latency_s']['p99'] for r in res
                   if (r.get('tick_latency_s') or {}).get('p99') is not None]
            rng = (lambda x, f: f'{f.format(min(x))}-{f.format(max(x))}' if x else 'n/a')
            lines.append(f'| {name} | {up} of {n} | {rng(rtf, "{:.3f}")} | '
                         f'{rng([100 * o for o in over], "{:.1f}")} % | '
                         f'{rng([100 * o for o in late], "{:.1f}")} % | '
                         f'{rng(p99, "{:.1f}")} |')
            print(lines[-1], flush=True)
            if name.endswith(')') and 'servo bank' in name and rtf:
                print(f'   median real-time factor {np.median(rtf):.3f}', flush=True)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text('\n'.join(lines) + '\n')
    print(f'wrote {args.out}')


if __name__ == '__main__':
    main()
