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
  step) survived for 3 s, by bisection, with each compensation mode;
* ``damping``: the compensating block's weights of eq. 19 and its gain against pushes and
  delay: for each row (path, gain, c0 = w^2, c1 = 2 zeta w), 60 s lock-step and 60 s with
  5 ms of sensor delay, and the pushes by a monotone sweep in 6.25 N steps (the largest
  magnitude below which every step of the sweep survives 3 s; bisection assumes a
  monotone outcome, which this biped does not have).

Writes docs/bench/closed_loop.json and .md (or --out).  Usage:

    python bench/bench_closed_loop.py [--sections long latency mass push damping] [--seconds 600]
"""

import argparse
import json
import math
from multiprocessing import Pool
from pathlib import Path
import sys
import time

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from biped_control.blocks.compensation import CompensationParams  # noqa: E402
from biped_control.plant.model import BipedModel  # noqa: E402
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


def survives(syn, mode, t_push, force, after=3.0, comp_params=None):
    """Return whether the biped is upright ``after`` seconds after the push."""
    res = cl.run(syn, t_push + after, compensation=mode, comp_params=comp_params,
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


#: (label, path, gain, w / 2 pi in Hz, zeta): the shipped weights first, then more damping
DAMPING_ROWS = (('none', 'none', 0.3, 0.5, 0.8),
                ('transducer, shipped (0.3, 0.5 Hz, zeta 0.8)', 'transducer', 0.3, 0.5, 0.8),
                ('auto, shipped weights (0.3, 0.5 Hz, zeta 0.8)', 'auto', 0.3, 0.5, 0.8),
                ('auto, 0.3, 0.5 Hz, zeta 1.2', 'auto', 0.3, 0.5, 1.2),
                ('auto, 0.4, 0.5 Hz, zeta 1.0', 'auto', 0.4, 0.5, 1.0),
                ('auto, 0.5, 0.5 Hz, zeta 1.5', 'auto', 0.5, 0.5, 1.5))
SWEEP_STEP, SWEEP_MAX = 6.25, 150.0


def _weights(gain, f_hz, zeta):
    w = 2.0 * math.pi * f_hz
    return CompensationParams(c0=w * w, c1=2.0 * zeta * w, gain=gain)


def _sweep(syn, mode, cp, t_push, direction):
    """Return the largest magnitude of the sweep below which every step survived 3 s."""
    f = SWEEP_STEP
    while f <= SWEEP_MAX and survives(syn, mode, t_push, [f * d for d in direction],
                                      comp_params=cp):
        f += SWEEP_STEP
    return f - SWEEP_STEP


def landing_figures(res: dict, syn, weight: float, share: float = 0.02) -> dict:
    """Return when the program's new anchor foot takes the load, and eq. 30's work before it.

    For every half step of the run after the first: the delay from the programmed anchor
    switch (the half-step boundary) to the first tick at which that foot carries ``share`` of
    the ``weight`` [N]; and the share of the compensating moments' sum |dM| (over all drives
    and ticks) that falls on ticks where the program's anchor foot carries less than that.
    """
    t, ka, f = res['t'], res['anchor'], res['forces']
    load = np.array([f[i, 3 * ka[i]:3 * ka[i] + 3].sum() for i in range(len(t))])
    low = load < share * weight
    half = 0.5 * syn.period
    delays = []
    for k in range(1, int(t[-1] / half)):
        i = np.searchsorted(t, k * half - 1e-9)
        j = i + int(np.argmax(~low[i:])) if np.any(~low[i:]) else len(t)
        if j < len(t) and t[j] < (k + 1) * half:
            delays.append(t[j] - t[i])
    dm = np.abs(res['dM']).sum(axis=1)
    return {'landing_delay_ms': 1000 * float(np.median(delays)) if delays else math.nan,
            'unloaded_dM_share': float(dm[low].sum() / dm.sum()) if dm.sum() else 0.0}


def _damping_row(args):
    synergy, (label, mode, gain, f_hz, zeta), start = args
    syn = Synergy.load(synergy)
    cp = _weights(gain, f_hz, zeta)
    lock = cl.run(syn, 60.0, compensation=mode, comp_params=cp)
    weight = 9.81 * BipedModel().params.body_mass
    row = {'lockstep': figures(lock), 'landing': landing_figures(lock, syn, weight),
           'delay 5 ms': figures(cl.run(syn, 60.0, compensation=mode, comp_params=cp,
                                        sensor_delay=0.005))}
    half = 0.5 * syn.period
    for name, d in (('sagittal', (1.0, 0.0, 0.0)), ('lateral', (0.0, 1.0, 0.0))):
        row[name] = [_sweep(syn, mode, cp, start + k * half / 4, d) for k in range(4)]
    print(f'damping {label}: {row["sagittal"]} {row["lateral"]}', flush=True)
    return label, row


def section_damping(synergy, start=2.0, workers=2):
    """Run the rows of DAMPING_ROWS: eq. 19's weights and the gain against pushes, delay."""
    with Pool(workers) as pool:
        return dict(pool.map(_damping_row, [(synergy, r, start) for r in DAMPING_ROWS]))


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
    if 'damping' in results:
        rows = results['damping']
        base = rows['none']
        lines.extend(['## The weights of eq. 19 against pushes and delay', '',
                      'Each row 60 s lock-step and 60 s with 5 ms of sensor delay (walked s, '
                      'ticks without ground force, CoP median cm), then the pushes (0.1 s on '
                      'the trunk at four phases of the step, N): a monotone sweep in '
                      f'{SWEEP_STEP:g} N steps, the largest magnitude below which every step '
                      'survived 3 s; the sums against feedforward alone (none).', '',
                      'The last column, from the lock-step run: the median delay from the '
                      "program's anchor switch to the new anchor foot carrying 2 % of the "
                      "weight, and the share of eq. 30's sum |dM| spent before it (on a foot "
                      'that carries nothing).', '',
                      '| row | lock-step | 5 ms delay | sagittal | lateral | '
                      'against none: sagittal, lateral; both | landing ms; dM before it |',
                      '|---|---|---|---|---|---|---|'])

        def walk(f):
            return (f'{f["walked_s"]:.0f} s, {f["no_force_ticks"]}, '
                    f'{100 * f["cop_err_median_m"]:.2f}')

        def ratio(r, keys):
            return sum(sum(r[k]) for k in keys) / sum(sum(base[k]) for k in keys)

        for label, r in rows.items():
            lines.append(f'| {label} | {walk(r["lockstep"])} | {walk(r["delay 5 ms"])} | '
                         + ' | '.join(' / '.join(f'{x:.0f}' for x in r[k])
                                      for k in ('sagittal', 'lateral'))
                         + f' | {ratio(r, ["sagittal"]):.1f}x, {ratio(r, ["lateral"]):.1f}x; '
                         f'{ratio(r, ["sagittal", "lateral"]):.1f}x | '
                         + (f'{r["landing"]["landing_delay_ms"]:.0f}; '
                            f'{100 * r["landing"]["unloaded_dM_share"]:.0f} % |'
                            if 'landing' in r else 'n/a |'))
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
              'push': lambda: section_push(syn),
              'damping': lambda: section_damping(a.synergy)}[sec]
        results[sec] = fn()
    out.parent.mkdir(parents=True, exist_ok=True)
    out.with_suffix('.json').write_text(json.dumps(results, indent=2, default=float))
    out.with_suffix('.md').write_text(markdown(results))
    print(f'-> {out}.json, {out}.md')


if __name__ == '__main__':
    main()
