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

"""Benchmark: the cost of synthesizing the gaits (eqs. 1-18) as the test suite and the CLI do.

One process, in this order: the level gait at S = 1 from the gait file's start; S = 0.8 and
1.2 from its Y0 (continuation, as the (S, T) map and test_synergy do); the upstairs,
downstairs and level_flat gaits; Fig. 7's case (S = 1, T = 2 s, one continuation step in T from
the level gait's Y0).  Per case: wall and CPU time, the half-step integrations, the evaluations
of the equations of dynamic connections (the integrator's right-hand side) and J.  It measures
the checkout it lies in, and uses only synthesize_gait, fig7_case and HalfStep, so a copy of
this file in an older checkout measures that one.  Usage:

    python bench/bench_synthesis.py [--out docs/bench] [--label TEXT]
"""

import argparse
import json
from pathlib import Path
import platform
import subprocess
import sys
import time

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from biped_control.plant.model import BipedModel  # noqa: E402
from biped_control.synthesis import synergy as synergy_mod  # noqa: E402
from biped_control.synthesis.synthesize import fig7_case, synthesize_gait  # noqa: E402


def _commit() -> str:
    """Return the commit of the imported package's checkout (or 'unknown')."""
    root = Path(synergy_mod.__file__).resolve().parents[2]
    try:
        return subprocess.run(['git', '-C', str(root), 'rev-parse', '--short', 'HEAD'],
                              capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return 'unknown'


def main() -> int:
    """Run the cases; write synthesis.json and .md into --out (or print only)."""
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--out', type=Path, default=None, help='folder for synthesis.json/.md')
    ap.add_argument('--label', default='', help='a word on the run for the table')
    args = ap.parse_args()
    calls = [0]
    orig = synergy_mod.HalfStep.accelerations

    def counted(self, *a, **k):
        calls[0] += 1
        return orig(self, *a, **k)
    synergy_mod.HalfStep.accelerations = counted
    bm = BipedModel()
    rows = []

    def case(name, fn):
        calls[0] = 0
        w, c = time.perf_counter(), time.process_time()
        syn = fn()
        rows.append({'case': name, 'wall_s': time.perf_counter() - w,
                     'cpu_s': time.process_time() - c, 'rhs_calls': calls[0],
                     'integrations': syn.meta['solver']['integrations'],
                     'J': syn.meta['solver']['J']})
        print(rows[-1], flush=True)
        return syn

    level = case('level S 1', lambda: synthesize_gait(bm, 'level', 1.0)[0])
    y0 = level.meta['Y0']
    for S in (0.8, 1.2):
        case(f'level S {S} (from S 1)', lambda S=S: synthesize_gait(bm, 'level', S, y0=y0)[0])
    for kind in ('upstairs', 'downstairs', 'level_flat'):
        case(kind, lambda kind=kind: synthesize_gait(bm, kind, 1.0)[0])
    case("Fig. 7's case (T 2 s, from level)", lambda: fig7_case(bm, steps=1, y0=y0)[0])
    total = {k: sum(r[k] for r in rows) for k in ('wall_s', 'cpu_s', 'rhs_calls', 'integrations')}
    res = {'commit': _commit(), 'label': args.label, 'python': platform.python_version(),
           'date': time.strftime('%Y-%m-%d %H:%M'), 'rows': rows, 'total': total}
    print(res['total'])
    if args.out:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / 'synthesis.json').write_text(json.dumps(res, indent=2))
        lines = [f"# Synthesis cost ({res['commit']}{', ' + args.label if args.label else ''}, "
                 f"{res['date']})", '',
                 '`python bench/bench_synthesis.py --out docs/bench`', '',
                 '| case | wall s | CPU s | right-hand sides | integrations | J |',
                 '|---|---|---|---|---|---|']
        for r in rows + [dict(total, case='total', J=float('nan'))]:
            lines.append(f"| {r['case']} | {r['wall_s']:.1f} | {r['cpu_s']:.1f} | "
                         f"{r['rhs_calls']} | {r['integrations']} | {r['J']:.1e} |")
        (args.out / 'synthesis.md').write_text('\n'.join(lines) + '\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
