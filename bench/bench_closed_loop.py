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

"""Benchmark: the closed loop of Fig. 18 on the shipped level gait (the one-process reference).

biped_control.run.control_loop.run, lock-step, deterministic; the synergy of `bash .ci/main`
(out/synergy/level/synergy.npz unless --synergy).  Sections (all by default):

* ``long``: a walk of --seconds (default 600) with each compensation mode: time upright,
  heading, the centre of pressure against the ZMP law by measured contact, the ticks without
  ground force, the share of single support in which the transducer method is valid;
* ``latency``: 60 s with sensor_delay 0.002 and 0.005 s, and at 100, 200 and 500 Hz control,
  without compensation, with the transducer path (the shipped graph) and with auto;
* ``mass``: 60 s with every segment mass of the plant 5 and 10 % above and below the model's,
  without and with the load estimate (control_loop.run's ``load_estimate``, 0.3 s);
* ``push``: the largest trunk push (0.1 s, sagittal +x and lateral +y, at four phases of the
  step) survived for 3 s, by bisection, with each compensation mode.

Writes docs/bench/closed_loop.json and .md (or --out).  Usage:

    python bench/bench_closed_loop.py [--sections long latency mass push] [--seconds 600]
"""

import argparse
import json
from pathlib import Path
import sys
import time

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from biped_control.run import control_loop as cl  # noqa: E402
from biped_control.synthesis.synergy import Synergy  # noqa: E402

MODES = ('none', 'gyro', 'transducer', 'auto')


def figures(res: dict) -> dict:
    """Return the summary figures worth a table (plain floats)."""
    s = cl.summarize(res)
    keep = ('walked_s', 'fallen', 'cop_err_median_m', 'cop_err_p95_m', 'no_force_ticks',
            'transducer_valid_frac', 'tipping_frac', 'heading_deg', 'distance_m', 'rms_all_deg',
            'path_share')
    return {k: s[k] for k in keep}


def section_long(syn, seconds):
    """Walk ``seconds`` with each compensation mode."""
    out = {}
    for mode in MODES:
        t = time.perf_counter()
        out[mode] = figures(cl.run(syn, seconds, compensation=mode))
        out[mode]['wall_s'] = time.perf_counter() - t
        print(f'long {mode}: {out[mode]}', flush=True)
    return out


def section_latency(syn, seconds=60.0):
    """Walk with a sensor delay and at lower control rates (none, transducer and auto)."""
    out = {}
    for mode in ('none', 'transducer', 'auto'):
        for label, kw in (('delay 2 ms', {'sensor_delay': 0.002}),
                          ('delay 5 ms', {'sensor_delay': 0.005}),
                          ('100 Hz', {'control_dt': 0.01}), ('200 Hz', {'control_dt': 0.005}),
                          ('500 Hz', {'control_dt': 0.002})):
            f = figures(cl.run(syn, seconds, compensation=mode, **kw))
            out[f'{mode}, {label}'] = f
            print(f'latency {mode} {label}: walked {f["walked_s"]:.2f} s', flush=True)
    return out


def section_mass(syn, seconds=60.0):
    """Walk with the plant's masses off the model's, without and with the load estimate."""
    out = {}
    for mode in ('none', 'transducer'):
        for le in (0.0, 0.3):
            for scale in (0.9, 0.95, 1.05, 1.1):
                f = figures(cl.run(syn, seconds, compensation=mode, plant_mass_scale=scale,
                                   load_estimate=le))
                key = f'{mode}, x{scale}' + (f', load estimate {le:g} s' if le else '')
                out[key] = f
                print(f'mass {key}: walked {f["walked_s"]:.2f} s', flush=True)
    return out


def survives(syn, mode, t_push, force, after=3.0):
    """Return whether the biped is upright ``after`` seconds after the push."""
    res = cl.run(syn, t_push + after, compensation=mode,
                 push=cl.Push(t_push, 'trunk', tuple(force), 0.1))
    return not res['fallen']


def largest_push(syn, mode, t_push, direction, hi=400.0, steps=6):
    """Return the largest push magnitude [N] survived (bisection on [0, hi])."""
    lo = 0.0
    if not survives(syn, mode, t_push, [0.0, 0.0, 0.0]):
        return float('nan')            # falls without a push
    for _ in range(steps):
        mid = 0.5 * (lo + hi)
        if survives(syn, mode, t_push, [mid * d for d in direction]):
            lo = mid
        else:
            hi = mid
    return lo


def section_push(syn, start=2.0):
    """Largest survived pushes: two directions, four phases of the step, every mode."""
    half = 0.5 * syn.period
    out = {}
    for mode in MODES:
        row = {}
        for name, d in (('sagittal', (1.0, 0.0, 0.0)), ('lateral', (0.0, 1.0, 0.0))):
            for k in range(4):
                t_push = start + k * half / 4
                row[f'{name} {k}/4'] = largest_push(syn, mode, t_push, d)
        out[mode] = row
        print(f'push {mode}: {row}', flush=True)
    return out


def markdown(results: dict) -> str:
    """Return the results as Markdown tables."""
    lines = ['# Closed loop of Fig. 18 (reference loop, lock-step)', '',
             f'Synergy: `{results["synergy"]}`.  Commands (from the repository root, after '
             '`source .ci/env.sh`):', '']
    for sec, cmd in results.get('commands', {}).items():
        lines.append(f'* {sec}: `{cmd.strip()}`')
    lines.append('')

    def table(title, rows):
        lines.extend([f'## {title}', '', '| run | walked s | CoP median cm | CoP p95 cm | '
                      'ticks without force | transducer valid | heading deg |',
                      '|---|---|---|---|---|---|---|'])
        for k, f in rows.items():
            lines.append(f'| {k} | {f["walked_s"]:.1f} | {100 * f["cop_err_median_m"]:.2f} | '
                         f'{100 * f["cop_err_p95_m"]:.2f} | {f["no_force_ticks"]} | '
                         f'{100 * f["transducer_valid_frac"]:.0f} % | {f["heading_deg"]:.1f} |')
        lines.append('')

    if 'long' in results:
        table(f'Long walk ({results["seconds"]:.0f} s)', results['long'])
    if 'latency' in results:
        table('Latency and control rate (60 s)', results['latency'])
    if 'mass' in results:
        table('Model error: plant masses (60 s)', results['mass'])
    if 'push' in results:
        cols = list(next(iter(results['push'].values())))
        lines.extend(['## Largest trunk push survived (N, 0.1 s, upright 3 s later)', '',
                      '| mode | ' + ' | '.join(cols) + ' |',
                      '|---|' + '---|' * len(cols)])
        for mode, row in results['push'].items():
            lines.append(f'| {mode} | ' + ' | '.join(f'{row[c]:.0f}' for c in cols) + ' |')
        lines.append('')
    return '\n'.join(lines)


def main(argv=None):
    """Run the chosen sections and write the results."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--synergy', default='out/synergy/level/synergy.npz')
    ap.add_argument('--sections', nargs='+', default=['long', 'latency', 'mass', 'push'])
    ap.add_argument('--seconds', type=float, default=600.0)
    ap.add_argument('--out', default='docs/bench/closed_loop')
    a = ap.parse_args(argv)
    syn = Synergy.load(a.synergy)
    out = Path(a.out)
    # sections not run this time keep their earlier results
    old = out.with_suffix('.json')
    results = json.loads(old.read_text()) if old.exists() else {}
    cmd = 'python bench/bench_closed_loop.py ' + ' '.join(argv or sys.argv[1:])
    results.update({'synergy': a.synergy, 'seconds': a.seconds})
    results.setdefault('commands', {}).update({sec: cmd for sec in a.sections})
    for sec in a.sections:
        fn = {'long': lambda: section_long(syn, a.seconds),
              'latency': lambda: section_latency(syn), 'mass': lambda: section_mass(syn),
              'push': lambda: section_push(syn)}[sec]
        results[sec] = fn()
    out.parent.mkdir(parents=True, exist_ok=True)
    out.with_suffix('.json').write_text(json.dumps(results, indent=2, default=float))
    out.with_suffix('.md').write_text(markdown(results))
    print(f'-> {out}.json, {out}.md')


if __name__ == '__main__':
    main()
