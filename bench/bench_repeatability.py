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

"""Benchmark: the paper's repeatability solver (eqs. 5, 8, 9, 17, 18) against scipy.optimize.root.

Both solve r(Y0) = Y0 - eta Y^T(Y0) = 0 (eqs. 14-15) for the same kinematic program, from the
same start, with the same half-step integrator; wall time, half-step integrations and the final
J are recorded in one run.  Usage:

    python bench/bench_repeatability.py [--gait level] [-S 1] [-T T] [--out docs/bench]
"""

import argparse
import json
import math
from pathlib import Path
import platform
import sys
import time

import numpy as np
from scipy.optimize import root

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from biped_control.synthesis.gait import KinematicProgram, load_gait  # noqa: E402
from biped_control.plant.model import BipedModel  # noqa: E402
from biped_control.synthesis.synergy import (ETA, HalfStep, SolverOptions,  # noqa: E402
                                             solve_repeatability)


TARGETS = (1e-8, 1e-12)


class RecordingHalfStep(HalfStep):
    """A half-step map that records (elapsed time, J of the evaluated state) per integration."""

    def start(self):
        """Start the clock."""
        self.t0 = time.perf_counter()
        self.trace = []

    def integrate(self, y0, dense=False, rtol=None):
        """Integrate and record the residual norm J of this state (and the tolerance used)."""
        out = super().integrate(y0, dense, rtol)
        yT = out[0] if dense else out
        J = float(np.linalg.norm(np.asarray(y0) - ETA @ yT)) if rtol is None else math.inf
        self.trace.append((time.perf_counter() - self.t0, J))  # loose runs never count as J
        return out


def _record(hs, name, wall, extra):
    rec = {'method': name, 'wall_s': wall, 'integrations': len(hs.trace),
           'J': min(j for _, j in hs.trace)}
    for tgt in TARGETS:
        hit = [(t, k + 1) for k, (t, j) in enumerate(hs.trace) if j <= tgt]
        rec[f'time_to_J<={tgt:g}'] = hit[0][0] if hit else None
        rec[f'integrations_to_J<={tgt:g}'] = hit[0][1] if hit else None
    rec.update(extra)
    return rec


def run_paper(bm, prog, y0, opts):
    """Run the paper's gradient + local method to J < 1e-14; return a result record."""
    hs = RecordingHalfStep(bm, prog, opts)
    hs.start()
    y, rep = solve_repeatability(hs, y0)
    wall = time.perf_counter() - hs.t0
    return _record(hs, 'paper: gradient (eq. 5) then local (eqs. 8-9, 17-18)', wall,
                   {'gradient_iterations': rep.gradient_iterations,
                    'newton_iterations': rep.newton_iterations, 'Y0': y.tolist()})


def run_scipy(bm, prog, y0, opts, method):
    """Run scipy.optimize.root on the same residual; return a result record."""
    hs = RecordingHalfStep(bm, prog, opts)
    hs.start()
    sol = root(hs.residual, np.asarray(y0, float), method=method,
               options={'xtol': 1e-14} if method == 'hybr' else {'xtol': 1e-14, 'ftol': 1e-14})
    wall = time.perf_counter() - hs.t0
    return _record(hs, f'scipy.optimize.root({method!r})', wall,
                   {'success': bool(sol.success), 'message': str(sol.message),
                    'Y0': sol.x.tolist()})


def main(argv=None):
    """Run the benchmark and write JSON and Markdown results."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--gait', default='level')
    ap.add_argument('-S', type=float, default=1.0)
    ap.add_argument('-T', type=float, default=None)
    ap.add_argument('--repeat', type=int, default=1)
    ap.add_argument('--out', type=Path, default=Path('docs/bench'))
    a = ap.parse_args(argv)
    bm = BipedModel()
    prog = KinematicProgram(bm, load_gait(a.gait), S=a.S, T=a.T)
    opts = SolverOptions(j_tol=1e-14)
    y0 = np.zeros(4)
    rows = []
    for _ in range(a.repeat):
        paper = run_paper(bm, prog, y0, opts)
        rows.append(paper)
        for method in ('hybr', 'lm'):
            rows.append(run_scipy(bm, prog, y0, opts, method))
    res = {'gait': a.gait, 'S': a.S, 'T': prog.T, 'start': y0.tolist(),
           'machine': {'python': platform.python_version(), 'cpu': platform.processor(),
                       'cores': __import__('os').cpu_count()},
           'date': time.strftime('%Y-%m-%d %H:%M:%S'), 'results': rows}
    a.out.mkdir(parents=True, exist_ok=True)
    (a.out / 'repeatability.json').write_text(json.dumps(res, indent=2))

    def cell(r, key):
        v = r[key]
        return '-' if v is None else (f'{v:.2f}' if isinstance(v, float) else str(v))
    lines = ['| method | time to J <= 1e-8 [s] (integrations) | time to J <= 1e-12 [s] '
             '(integrations) | total [s] | integrations | best J |',
             '|---|---|---|---|---|---|']
    for r in rows:
        lines.append(f"| {r['method']} | {cell(r, 'time_to_J<=1e-08')} "
                     f"({cell(r, 'integrations_to_J<=1e-08')}) | {cell(r, 'time_to_J<=1e-12')} "
                     f"({cell(r, 'integrations_to_J<=1e-12')}) | {r['wall_s']:.2f} | "
                     f"{r['integrations']} | {r['J']:.1e} |")
    table = '\n'.join(lines)
    (a.out / 'repeatability.md').write_text(
        f"Repeatability solver benchmark ({a.gait}, S = {a.S}, T = {prog.T} s, start Y0 = 0), "
        f"{res['date']}\n\n{table}\n")
    print(table)


if __name__ == '__main__':
    main()
