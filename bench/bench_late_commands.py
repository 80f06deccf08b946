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

"""Benchmark: late commands in the reference loop, held at their value or to first order.

In real time the graph's command for a tick sometimes arrives after the plant has stepped it
(plant_simulator's ``late_command_ticks``: 9-27 % of the ticks in processes mode at 250 Hz,
docs/bench/realtime.md).  The plant then steps on the newest earlier demand, held at its value
(``command_hold: zero_order``) or extrapolated with the rate the servo sent with it
(``first_order``).  This runs the same thing deterministically in the reference loop
(biped_control.run.control_loop.run with ``late_share``: each tick drawn late with that
probability, seeded) at the processes-mode rate, 250 Hz, with the graph file's compensation
and servos, without delay and with one tick of it (``sensor_delay`` 4 ms: what the plant's
``pipeline`` runs).  Per run: seconds upright, ticks without ground force, the CoP against the
law in measured single support (median, p95) and the heading at the end.  Writes
docs/bench/late_commands.md and .json (or --out).  Usage (about 8 min on 2 cores):

    python bench/bench_late_commands.py [--seconds 60] [--shares 0,0.1,0.2,0.3] [--out FILE]
"""

import argparse
import itertools
import json
from multiprocessing import Pool
from pathlib import Path
import sys

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from biped_control.run import control_loop  # noqa: E402
from biped_control.run.graph_config import load_graph_config  # noqa: E402
from biped_control.synergy_file import Synergy  # noqa: E402

PERIOD = 0.004                   # s: the processes-mode rate of the real-time must-hold
DELAYS = (0.0, 0.004)
HOLDS = ('zero_order', 'first_order')


def one(job: tuple) -> dict:
    """Run one case; return its figures."""
    synergy, seconds, share, hold, delay, seed = job
    cfg = load_graph_config(None)
    syn = Synergy.load(synergy)
    res = control_loop.run(syn, seconds, control_dt=PERIOD, sensor_delay=delay,
                           compensation=cfg['compensation'], bandwidth_hz=cfg['bandwidth_hz'],
                           frontal_bandwidth_hz=cfg['frontal_bandwidth_hz'],
                           late_share=share, command_hold=hold, seed=seed)
    s = control_loop.summarize(res)
    return {'late_share': share, 'command_hold': hold, 'sensor_delay': delay, 'seed': seed,
            'late_ticks': int(res['late'].sum()), 'ticks': len(res['t']),
            **{k: s[k] for k in ('walked_s', 'fallen', 'no_force_ticks', 'cop_err_median_m',
                                 'cop_err_p95_m', 'heading_deg')}}


def main() -> None:
    """Run the grid (two processes), write the table."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--synergy', default='out/synergy/level/synergy.npz')
    ap.add_argument('--seconds', type=float, default=60.0)
    ap.add_argument('--shares', default='0,0.1,0.2,0.3')
    ap.add_argument('--seed', type=int, default=1)
    ap.add_argument('--out', default='docs/bench/late_commands.md')
    a = ap.parse_args()
    shares = [float(x) for x in a.shares.split(',')]
    jobs = [(a.synergy, a.seconds, share, hold, delay, a.seed)
            for delay, share, hold in itertools.product(DELAYS, shares, HOLDS)
            if share > 0 or hold == HOLDS[0]]        # without late ticks the hold is moot
    with Pool(2) as pool:
        rows = pool.map(one, jobs)
    comp = load_graph_config(None)['compensation']
    lines = ['# Late commands in the reference loop (issue 8)', '',
             f'`python bench/bench_late_commands.py --seconds {a.seconds:g} --shares '
             f'{a.shares} --seed {a.seed}`: control_loop.run at {1 / PERIOD:g} Hz, '
             f'{a.seconds:g} s, compensation {comp} (config/graph.yaml), each tick drawn late '
             'with the probability of the row (its demand arrives after the plant stepped it: '
             'the plant steps it on the previous tick\'s, held as `command_hold` says). CoP '
             'against the law in measured single support.', '',
             '| sensor delay ms | late share | hold | upright s | ticks without ground force '
             '| CoP median / p95 cm | heading deg |', '|---|---|---|---|---|---|---|']
    for r in rows:
        lines.append(
            f"| {r['sensor_delay'] * 1e3:g} | {r['late_share']:g} "
            f"({r['late_ticks']} of {r['ticks']}) | "
            f"{r['command_hold'] if r['late_share'] else '-'} | "
            f"{'falls ' if r['fallen'] else ''}{r['walked_s']:.1f} | {r['no_force_ticks']} | "
            f"{100 * r['cop_err_median_m']:.2f} / {100 * r['cop_err_p95_m']:.2f} | "
            f"{r['heading_deg']:.1f} |")
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text('\n'.join(lines) + '\n')
    out.with_suffix('.json').write_text(json.dumps(rows, indent=1) + '\n')
    print('\n'.join(lines))


if __name__ == '__main__':
    main()
