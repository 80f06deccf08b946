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

"""Benchmark: whether the synergy replanner (eqs. 40-67) saves the biped from a push.

The composed lock-step graph of config/graph.yaml (compensation: transducer, or
``--compensation``) on the shipped level synergy, a trunk push of 0.1 s, for ``--seconds``
of sim time, three ways:

* ``none``: without the replanner (the compensating moments alone);
* ``replanner``: with it (``graph.replanner``: the library, ``--threshold``);
* ``oracle``: without it, but with a gait_change to each synergy of the library stamped just
  after the push (the generators switch at the first step boundary after it and stay):
  whether any (S, T) of the library would have saved the walk, whatever the decision.

Also the largest RMS deviation of the external synergy the replanner saw in a walk without a
push (``nominal``).  Prints one JSON line per run and writes them to --out.  Usage:

    python bench/bench_replanner.py --library out/synergy/library/index.json
        --push=-30,0 --push=30,0 --at 1.6 [--oracle] [--seconds 8]
        [--compensation none|gyro|transducer|auto] [--angles A,B,...]
        [--hold-steps N] [--out FILE]
"""

import argparse
import json
from pathlib import Path
import sys
import time

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from biped_control.run.graph_config import load_graph_config  # noqa: E402
from biped_control.run.launch_graph import run_composed  # noqa: E402
from biped_control.synthesis.replanning import SynergyLibrary  # noqa: E402


def walk(synergy: str, seconds: float, push=None, replanner=None, gait_change=None,
         library=(), compensation=None) -> dict:
    """Run the composed graph once; return fallen (and when), the replanner's record, wall time."""
    cfg = load_graph_config(None)
    cfg.update(synergy_file=synergy, duration=seconds, bag=False, out='runs',
               push=push, replanner=replanner, gait_change=gait_change,
               synergy_library=list(library))
    if compensation is not None:
        cfg['compensation'] = compensation
    t0 = time.perf_counter()
    res = run_composed(cfg, log=lambda *a: None)
    rec = res.get('replanner') or {}
    return {'fallen': bool(res['fallen']), 'fall_time': res.get('fall_time'),
            'wall_s': round(time.perf_counter() - t0, 1),
            'commands': [(c['S'], c['T'], round(c['t_switch'], 4)) for c in
                         rec.get('commands', [])],
            'decisions': [(round(d['t'], 3), [round(x, 3) for x in d['p_a']])
                          for d in rec.get('decisions', []) if d['commands']],
            'max_deviation': rec.get('max_deviation')}


def main(argv=None) -> int:
    """Run the sections; write the JSON lines."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--synergy', default='out/synergy/level/synergy.npz')
    ap.add_argument('--library', default='out/synergy/library/index.json')
    ap.add_argument('--push', action='append', default=None,
                    help='a push fx,fy in N on the trunk for 0.1 s (repeat it; default '
                    '-30,0 30,0 -70,0; a minus sign needs --push=-30,0)')
    ap.add_argument('--at', type=float, default=1.6, help='push time, s')
    ap.add_argument('--seconds', type=float, default=8.0)
    ap.add_argument('--threshold', type=float, default=None,
                    help="the replanner's threshold, rad (default: its own, 0.015)")
    ap.add_argument('--angles', default=None, help="the replanner's angles: comma-separated "
                    'external angles of the criterion of eqs. 53-57, or "all" (default: its '
                    "own, the anchor leg's pitch angles)")
    ap.add_argument('--hold-steps', type=int, default=None, help="the replanner's hold_steps "
                    '(default: its own)')
    ap.add_argument('--oracle', action='store_true', help='also the oracle (slow: one walk '
                    'per library synergy and push)')
    ap.add_argument('--compensation', default=None,
                    choices=['none', 'gyro', 'transducer', 'auto'],
                    help="the compensator's path instead of config/graph.yaml's")
    ap.add_argument('--out', type=Path, default=Path('docs/bench/replanner.jsonl'))
    a = ap.parse_args(argv)
    comp = {'compensation': a.compensation}
    a.push = a.push or ['-30,0', '30,0', '-70,0']
    rep = {'library': a.library}
    if a.threshold is not None:
        rep['threshold'] = a.threshold
    if a.angles is not None:
        rep['angles'] = '' if a.angles == 'all' else a.angles
    if a.hold_steps is not None:
        rep['hold_steps'] = a.hold_steps
    lib = SynergyLibrary.from_index(a.library)
    rows = []

    def emit(row):
        print(json.dumps(row), flush=True)
        rows.append(row)
    emit({'run': 'nominal', **walk(a.synergy, a.seconds, replanner=rep, **comp)})
    for spec in a.push:
        fx, fy = (float(x) for x in spec.split(','))
        push = {'t': a.at, 'body': 'trunk', 'force': [fx, fy, 0.0]}
        emit({'run': 'none', 'push': [fx, fy], **walk(a.synergy, a.seconds, push, **comp)})
        emit({'run': 'replanner', 'push': [fx, fy],
              **walk(a.synergy, a.seconds, push, rep, **comp)})
        if a.oracle:
            for q in lib.points:
                if not q.available:
                    continue
                gc = {'t': a.at + 0.05, 'S': q.S, 'T': q.T}
                emit({'run': 'oracle', 'push': [fx, fy], 'to': [q.S, q.T],
                      **walk(a.synergy, a.seconds, push, gait_change=gc,
                             library=[str(q.path)], **comp)})
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(''.join(json.dumps(r) + '\n' for r in rows))
    return 0


if __name__ == '__main__':
    sys.exit(main())
