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

"""Benchmark: is the missing delay margin a matter of servo tuning? A diagnosis for issue 8.

The reference loop (biped_control.run.control_loop.run, lock-step, no compensation, the
shipped level gait) over a grid of servo designs: the pressure lag tau_a, the damping ratio
zeta and the leg/trunk bandwidth of make_servo_params, each with sensor_delay 0, 2 and 5 ms;
then the first 0.2 s of the shipped design with 2 ms, tick by tick (joint errors, ankle
torques, pad forces), and the same delay from six phases of the step, to show where the walk
is lost.  Writes docs/bench/delay_margin.md (or
--out).  Usage:

    python bench/bench_delay_margin.py [--synergy out/synergy/level/synergy.npz] [--seconds 3]
"""

import argparse
import itertools
from pathlib import Path
import sys

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from biped_control.blocks.program import make_servo_params  # noqa: E402
from biped_control.plant.model import SIDES, TRANSDUCERS  # noqa: E402
from biped_control.run import control_loop  # noqa: E402
from biped_control.synergy_file import Synergy  # noqa: E402

TAUS, ZETAS, BANDWIDTHS, DELAYS = (0.01, 0.02, 0.03), (0.5, 0.8, 1.2), (4.0, 6.0, 8.0), \
    (0.0, 0.002, 0.005)


def cell(syn, seconds, tau, zeta, bw, delay) -> str:
    """Return 'up 0.15' (RMS tracking error, deg) or 'falls 0.58' (s) for one run."""
    try:
        sp = make_servo_params(syn, bw, 1.0, zeta, tau)
    except ValueError:
        return 'unstable (Routh)'
    out = control_loop.run(syn, seconds, control_dt=0.002, sensor_delay=delay, servo_params=sp)
    e = np.degrees(np.asarray(out['q']) - np.asarray(out['q_ref']))[:, :7]
    rms = float(np.sqrt(np.nanmean(e ** 2)))
    return f'falls {out["t_fall"]:.2f} s' if out['fallen'] else f'up, {rms:.2f} deg'


def main() -> None:
    """Run the grid and the transient; write the table."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--synergy', default='out/synergy/level/synergy.npz')
    ap.add_argument('--seconds', type=float, default=3.0)
    ap.add_argument('--out', default='docs/bench/delay_margin.md')
    a = ap.parse_args()
    syn = Synergy.load(a.synergy)
    lines = ['# Delay margin of the reference loop: servo designs (issue 8)', '',
             f'`python bench/bench_delay_margin.py --seconds {a.seconds:g}`: '
             f'control_loop.run, lock-step at 500 Hz, no compensation, {a.seconds:g} s from '
             'the first left heel strike; cells: upright (RMS tracking error of the leg and '
             'trunk drives) or the time of the fall.', '',
             '| tau_a s | zeta | bandwidth Hz | '
             + ' | '.join(f'delay {d * 1e3:g} ms' for d in DELAYS) + ' |',
             '|---|---|---|' + '---|' * len(DELAYS)]
    for tau, zeta, bw in itertools.product(TAUS, ZETAS, BANDWIDTHS):
        row = [cell(syn, a.seconds, tau, zeta, bw, d) for d in DELAYS]
        lines.append(f'| {tau:g} | {zeta:g} | {bw:g} | ' + ' | '.join(row) + ' |')
        print(lines[-1], flush=True)
    out = control_loop.run(syn, 0.2, control_dt=0.002, sensor_delay=0.002, stop_on_fall=False)
    e = np.degrees(np.asarray(out['q']) - np.asarray(out['q_ref']))
    tq, F = np.asarray(out['torques']), np.asarray(out['forces'])
    lines += ['', 'The shipped design (tau_a 0.03 s, zeta 0.8, 6 Hz) with a 2 ms delay, '
              'every 20 ms:', '',
              '| t s | left ankle error deg | right ankle error deg | ankle torques N m | '
              'pad forces N (' + ', '.join(f'{sd}_{nm}' for sd in SIDES for nm in TRANSDUCERS)
              + ') |', '|---|---|---|---|---|']
    for k in range(0, len(out['t']), 10):
        lines.append(f'| {out["t"][k]:.2f} | {e[k, 0]:.1f} | {e[k, 3]:.1f} | '
                     f'{tq[k, 0]:.0f}, {tq[k, 3]:.0f} | '
                     + ', '.join(f'{x:.0f}' for x in F[k]) + ' |')
    T = syn.period
    lines += ['', 'The shipped design with 2 ms from other phases of the step (`t0`): the '
              'first tick without any pad force and the fall, in s after the start:', '',
              '| t0 / T | first tick without ground force | fall |', '|---|---|---|']
    for u0 in (0.0, 0.2, 0.3, 0.4, 0.6, 0.8):
        r = control_loop.run(syn, 3.0, control_dt=0.002, sensor_delay=0.002, t0=u0 * T)
        none = np.flatnonzero(np.asarray(r['forces']).sum(axis=1) < 1.0)
        first = f'{r["t"][none[0]]:.3f}' if len(none) else '-'
        fall = f'{r["t_fall"]:.3f}' if r['fallen'] else 'upright'
        lines.append(f'| {u0:g} | {first} | {fall} |')
    Path(a.out).write_text('\n'.join(lines) + '\n')
    print('\n'.join(lines[-12:]))


if __name__ == '__main__':
    main()
