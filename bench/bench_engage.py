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

"""Benchmark: the compensating block engaged at the margin's dashed line, or always.

The paper after eq. 74: inside the admissible region of Fig. 14 "the perturbations ... will be
automatically compensated"; outside it the compensation must be engaged, "in fact ... earlier",
at a margin coefficient (the dashed line).  The reference loop (control_loop.run, lock-step,
500 Hz, the shipped level gait) with ``engage_margin`` None (always engaged), 0.5 and 0.8, for
each compensation path, against trunk pushes of 0.1 s at two phases of the step; a cell is '.'
when the biped is upright 3 s after the push, 'F' when it fell.  Writes docs/bench/engage.md
(or --out).  Usage:

    python bench/bench_engage.py [--synergy out/synergy/level/synergy.npz]
"""

import argparse
from pathlib import Path
import sys

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from biped_control.run import control_loop as cl  # noqa: E402
from biped_control.synergy_file import Synergy  # noqa: E402

PUSHES = ((15, 0), (20, 0), (25, 0), (30, 0), (-20, 0), (-30, 0), (0, 40), (0, 60))
TIMES = (1.5, 1.75)
MODES = ('transducer', 'auto', 'gyro')
ENGAGE = (None, 0.5, 0.8)


def main() -> None:
    """Run the grid; write the table."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--synergy', default='out/synergy/level/synergy.npz')
    ap.add_argument('--out', default='docs/bench/engage.md')
    a = ap.parse_args()
    syn = Synergy.load(a.synergy)
    head = ' | '.join(f'{fx:+d} N x' if fx else f'{fy:+d} N y' for fx, fy in PUSHES)
    lines = ['# The compensating block engaged by the stability margin (eqs. 72-74)', '',
             '`python bench/bench_engage.py`: the reference loop, pushes on the trunk for '
             '0.1 s at t (x forward, y left); "." upright 3 s later, "F" fell.', '',
             f'| path | engaged | t s | {head} |', '|---|---|---|' + '---|' * len(PUSHES)]
    for mode in MODES:
        for em in ENGAGE:
            for t in TIMES:
                cells = []
                for fx, fy in PUSHES:
                    r = cl.run(syn, t + 3.0, control_dt=0.002, compensation=mode,
                               engage_margin=em,
                               push=cl.Push(t, 'trunk', (float(fx), float(fy), 0.0)))
                    cells.append('F' if r['fallen'] else '.')
                when = 'always' if em is None else f'margin < {em:g}'
                lines.append(f'| {mode} | {when} | {t:g} | ' + ' | '.join(cells) + ' |')
                print(lines[-1], flush=True)
    Path(a.out).write_text('\n'.join(lines) + '\n')


if __name__ == '__main__':
    main()
