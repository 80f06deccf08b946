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

"""Benchmark: why a plant 10 % lighter than the model falls, with or without a load estimate.

The reference loop (control_loop.run, lock-step 500 Hz, the shipped level gait, no
compensation) on a plant whose every mass and inertia is 10 % below the model's.  K_j
carries the model's loads times a scale: 1 (no estimate), the true 0.9 from the start, the
true 0.9 only from a later time (an estimate that needed that long), and the load estimate
of control_loop.run (the transducers' total over the vertical ground force the synergy plans
at that phase, low-passed: 0.3 and 1 s; blocks/load_estimate.py).  Writes
docs/bench/model_error.md (or --out).  Usage:

    python bench/bench_model_error.py [--synergy out/synergy/level/synergy.npz] [--seconds 20]
"""

import argparse
from pathlib import Path
import sys

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from biped_control.blocks import program  # noqa: E402
from biped_control.run import control_loop  # noqa: E402
from biped_control.synergy_file import Synergy  # noqa: E402

MASS = 0.9


def walk(syn, seconds, scale_from=None, load_estimate=0.0):
    """Return the summary of one run; K_j's loads are x MASS from ``scale_from`` s on."""
    loads = program.LoadFeedforward.loads

    def scaled(self, t):
        c = MASS if scale_from is not None and t >= scale_from else 1.0
        return tuple(c * x for x in loads(self, t))
    program.LoadFeedforward.loads = scaled
    try:
        res = control_loop.run(syn, seconds, plant_mass_scale=MASS, load_estimate=load_estimate)
    finally:
        program.LoadFeedforward.loads = loads
    return control_loop.summarize(res, settle=1.0)


def main() -> None:
    """Run the cases, write the table."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--synergy', default='out/synergy/level/synergy.npz')
    ap.add_argument('--seconds', type=float, default=20.0)
    ap.add_argument('--out', default='docs/bench/model_error.md')
    args = ap.parse_args()
    syn = Synergy.load(args.synergy)
    cases = [('the model\'s loads (no estimate)', {}),
             ('x 0.9 from the start (the true scale)', {'scale_from': 0.0}),
             ('x 0.9 from 0.2 s', {'scale_from': 0.2}),
             ('x 0.9 from 0.55 s (one step)', {'scale_from': 0.55}),
             ('x 0.9 from 1.5 s', {'scale_from': 1.5}),
             ('the load estimate (over the planned ground force), 0.3 s (control_loop.run)',
              {'load_estimate': 0.3}),
             ('the load estimate (over the planned ground force), 1 s', {'load_estimate': 1.0})]
    lines = ['# A plant 10 % lighter than the model (issue 8, model error)', '',
             f'`python bench/bench_model_error.py --seconds {args.seconds:g}`: the reference '
             'loop, lock-step 500 Hz, no compensation, every mass and inertia of the plant x 0.9; '
             'K_j from the model\'s loads times the scale of each row.', '',
             '| K_j loads | walked s | RMS joint error deg | CoP median cm |', '|---|---|---|---|']
    for name, kw in cases:
        s = walk(syn, args.seconds, **kw)
        lines.append(f'| {name} | {s["walked_s"]:.2f}{" (fell)" if s["fallen"] else ""} | '
                     f'{s["rms_all_deg"]:.2f} | {100 * s["cop_err_median_m"]:.2f} |')
        print(lines[-1], flush=True)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text('\n'.join(lines) + '\n')
    print(f'wrote {args.out}')


if __name__ == '__main__':
    main()
