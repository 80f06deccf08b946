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

"""Benchmark: real-time factor of the lock-step graph, composed, against the one-process floor.

For each control rate the same scenario (level gait, `--seconds` of sim time, no recording)
runs (a) as the composed node graph under launch_graph's executor and (b) as the same loop in
one Python process without ROS (biped_control.control_loop.run): the floor.  Usage:

    python bench/bench_graph.py [--rates 200 500 1000] [--seconds 2] [--out docs/bench]
"""

import argparse
import json
from pathlib import Path
import sys
import time

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from biped_control import control_loop  # noqa: E402
from biped_control.launch_graph import load_graph_config, run_composed  # noqa: E402
from biped_control.synergy import Synergy  # noqa: E402


def main(argv=None):
    """Run the benchmark; write JSON and a Markdown table."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--synergy', default='out/synergy/level/synergy.npz')
    ap.add_argument('--rates', type=float, nargs='+', default=[200.0, 500.0, 1000.0])
    ap.add_argument('--seconds', type=float, default=2.0)
    ap.add_argument('--clock-every', type=int, nargs='+', default=[1, 10])
    ap.add_argument('--out', type=Path, default=Path('docs/bench'))
    a = ap.parse_args(argv)
    syn = Synergy.load(a.synergy)
    rows = []
    for hz in a.rates:
        dt = 1.0 / hz
        row = {'rate_hz': hz}
        for ce in a.clock_every:
            cfg = load_graph_config(None)
            cfg.update(synergy_file=a.synergy, control_period=dt, duration=a.seconds,
                       bag=False, clock_every=ce)
            res = run_composed(cfg, log=lambda *x: None)
            row[f'composed_rtf_clock{ce}'] = res['real_time_factor']
            row[f'composed_fallen_clock{ce}'] = res['fallen']
            row['executor'] = res['executor']
        t0 = time.perf_counter()
        floor = control_loop.run(syn, a.seconds, control_dt=dt)
        wall = time.perf_counter() - t0
        row.update(floor_rtf=a.seconds / wall, floor_fallen=bool(floor['fallen']))
        rows.append(row)
        print(row, flush=True)
    # tick latency in real-time mode (state published -> the 8th servo command received)
    lat = {}
    for hz in a.rates:
        cfg = load_graph_config(None)
        cfg.update(synergy_file=a.synergy, control_period=1.0 / hz, duration=a.seconds,
                   bag=False, timing='realtime', clock_every=10)
        res = run_composed(cfg, log=lambda *x: None)
        lat[hz] = {**res['tick_latency_s'], 'fallen': res['fallen'],
                   'rtf': res['real_time_factor']}
        print(hz, lat[hz], flush=True)
    a.out.mkdir(parents=True, exist_ok=True)
    (a.out / 'graph_rtf.json').write_text(json.dumps({
        'date': time.strftime('%Y-%m-%d %H:%M:%S'), 'seconds': a.seconds, 'rows': rows,
        'realtime_latency': {str(k): v for k, v in lat.items()}},
        indent=2))
    head = ' | '.join(f'composed, /clock every {ce} tick(s)' for ce in a.clock_every)
    lines = [f'| control rate | {head} | one process, no ROS (floor) |',
             '|---' * (2 + len(a.clock_every)) + '|']
    for r in rows:
        cells = ' | '.join(f"{r[f'composed_rtf_clock{ce}']:.2f}x"
                           f"{' (fell)' if r[f'composed_fallen_clock{ce}'] else ''}"
                           for ce in a.clock_every)
        lines.append(f"| {r['rate_hz']:.0f} Hz | {cells} | {r['floor_rtf']:.2f}x"
                     f"{' (fell)' if r['floor_fallen'] else ''} |")
    lines += ['', '| real time at | tick latency p50 | p99 | ticks measured | fell |',
              '|---|---|---|---|---|']
    for hz, v in lat.items():
        p50 = f"{v['p50'] * 1e3:.2f} ms" if v['p50'] is not None else '-'
        p99 = f"{v['p99'] * 1e3:.2f} ms" if v['p99'] is not None else '-'
        lines.append(f"| {hz:.0f} Hz | {p50} | {p99} | {v['ticks']} | {v['fallen']} |")
    (a.out / 'graph_rtf.md').write_text('\n'.join(lines) + '\n')
    print('\n'.join(lines))


if __name__ == '__main__':
    main()
