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

"""Benchmark: the level gait's ZMP law inside the triangle A, B, C, against the shipped one.

Each variant is the shipped config/gait.yaml with keys of ``gaits.level.biometric`` changed
(``heel_margin``, ``toe_margin``, ``edge_step``: the law's path inside the triangle;
``land_blend``: the foot's blend to flat before foot flat), synthesized into a temporary
folder with ``synthesize_gait`` and walked by the reference loop (control_loop.run,
lock-step).  Figures by measured contact (control_loop.summarize, 2 s settle): CoP against
the law in single support (median, p95), the share of single support with all three pads
at 10 N or more (the transducer method's condition), ticks without ground force; then the
margins of issue 8 (5 ms of sensor delay, 100 Hz control, a plant 10 % heavier with the load
estimate) and a forward trunk push (0.1 s at 2 s + four phases of the step, no compensation).
A table of the shares of single support each pad is unloaded, by tenth of the half step
from the programmed landing, shows where the transducer method is lost; two more give the
landing heel's height before its programmed strike, in the program and in the plant.  Writes
docs/bench/zmp_law.md (or --out).  Usage (about 8 min on 2 cores):

    python bench/bench_zmp_law.py [--seconds 20] [--jobs 2]
"""

import argparse
import copy
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
import subprocess
import sys
import tempfile

import numpy as np
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

ROOT = Path(__file__).resolve().parents[1]
MARGINS = {'heel_margin': 0.06, 'toe_margin': 0.03, 'edge_step': 0.015}
VARIANTS = [('shipped (A -> N -> B-C over phase b)', {}),
            ('inside the triangle: heel 6 cm, toes 3 cm, edge steps 0.015', MARGINS),
            ('same, land_blend 0.04', {**MARGINS, 'land_blend': 0.04}),
            ('same, land_blend 0.035', {**MARGINS, 'land_blend': 0.035})]


def synthesize(over: dict, folder: Path) -> Path:
    """Write the gait file with ``over`` applied, synthesize the level gait; return its npz."""
    g = yaml.safe_load((ROOT / 'config' / 'gait.yaml').read_text())
    g = copy.deepcopy(g)
    g['gaits']['level']['biometric'].update(over)
    folder.mkdir(parents=True, exist_ok=True)
    (folder / 'gait.yaml').write_text(yaml.safe_dump(g))
    subprocess.run([sys.executable, '-m', 'biped_control.synthesis.synthesize', '--gait', 'level',
                    '--gaits', str(folder / 'gait.yaml'), '--out', str(folder), '-q',
                    '--no-plots'], check=True, cwd=ROOT)
    return folder / 'level' / 'synergy.npz'


def by_phase(res: dict, half: float) -> list:
    """Return per tenth of the half step: (share of SS, A low, B or C low) in measured SS."""
    from biped_control.blocks.transducer import LOAD_THRESHOLD, measured_support
    t, a = res['t'], res['anchor']
    sw = np.where(np.diff(a) != 0)[0] + 1
    tau = np.full(len(t), np.nan)
    for i0, i1 in zip(sw[:-1], sw[1:]):
        tau[i0:i1] = (t[i0:i1] - t[i0]) / half
    sel = (t >= 2.0) & np.isfinite(tau)
    ms = measured_support(res['forces'][sel])
    tau, single, low = tau[sel], ms['single'], ms['pads'] < LOAD_THRESHOLD
    rows = []
    for lo in np.arange(0.0, 1.0, 0.1):
        m = (tau >= lo) & (tau < lo + 0.1)
        s = m & single
        n = max(1, int(s.sum()))
        rows.append((float(s.sum() / max(1, m.sum())), float(low[s, 0].sum() / n),
                     float((low[s, 1] | low[s, 2]).sum() / n)))
    return rows


APPROACH_MS = (-40, -30, -20, -10, -5)


def heel_approach(syn) -> list:
    """Return the programmed height [mm] of the landing heel pad before its touchdown.

    The biped placed on the program (Plant.reset_from_synergy, no settling) at the given
    milliseconds before the right foot's programmed heel strike at T/2.
    """
    from biped_control.plant.model import BipedModel
    from biped_control.plant.simulation import Plant
    plant = Plant(BipedModel())
    out = []
    for ms in APPROACH_MS:
        plant.reset_from_synergy(syn, syn.period / 2 + ms / 1000.0, settle=False)
        out.append(1000.0 * float(plant.pad_positions()[3, 2]))
    return out


def walked_heel(syn, seconds: float = 6.0) -> list:
    """Return the plant's landing heel pad height [mm] at APPROACH_MS from programmed strikes.

    The reference loop (transducer path) with Plant.step wrapped to record the pad heights
    after every control tick; for each heel strike k T/2 (k = 3, ...; right foot for odd k),
    the height of that foot's pad A at each offset, averaged over the strikes.
    """
    from biped_control.plant import simulation
    from biped_control.run import control_loop as cl
    rec = []
    step = simulation.Plant.step

    def recording(self, torques, n_substeps=1):
        step(self, torques, n_substeps)
        rec.append((self.time, *self.pad_positions()[:, 2]))
    simulation.Plant.step = recording
    try:
        cl.run(syn, seconds, compensation='transducer')
    finally:
        simulation.Plant.step = step
    r = np.array(rec)
    half = syn.period / 2
    out = []
    for ms in APPROACH_MS + (0,):
        h = []
        for k in range(3, int(r[-1, 0] / half)):
            i = int(np.argmin(np.abs(r[:, 0] - (k * half + ms / 1000.0))))
            h.append(r[i, 1 + (3 if k % 2 else 0)])
        out.append(1000.0 * float(np.mean(h)))
    return out


def case(args: tuple) -> dict:
    """Synthesize one variant and run its walks; return its figures."""
    name, over, seconds, folder = args
    from biped_control.run import control_loop as cl
    from biped_control.synergy_file import Synergy
    import json
    path = synthesize(over, Path(folder))
    syn = Synergy.load(path)
    summary = json.loads((path.parent / 'summary.json').read_text())
    out = {'name': name, 'over': over, 'psi': summary.get('psi_range_deg'),
           'approach': heel_approach(syn), 'walked_heel': walked_heel(syn)}

    def walk(dur, **kw):
        res = cl.run(syn, dur, **kw)
        return res, cl.summarize(res, settle=2.0)
    res, out['transducer'] = walk(seconds, compensation='transducer')
    out['phases'] = by_phase(res, syn.period / 2)
    out['none'] = walk(seconds, compensation='none')[1]
    out['delay'] = walk(60.0, compensation='transducer', sensor_delay=0.005)[1]
    out['100hz'] = walk(seconds, compensation='transducer', control_dt=0.01)[1]
    out['heavy'] = walk(30.0, compensation='transducer', plant_mass_scale=1.1,
                        load_estimate=0.3)[1]
    pushes = {}
    for F in (10.0, 15.0):
        kicks = [cl.Push(t=2.0 + ph * syn.period / 2, force=(F, 0.0, 0.0))
                 for ph in (0.0, 0.25, 0.5, 0.75)]
        pushes[F] = sum(not cl.run(syn, 6.0, push=k)['fallen'] for k in kicks)
    out['pushes'] = pushes
    return out


def fmt(s: dict) -> str:
    """Return 'walked, CoP median/p95 cm, valid %, no-force ticks' of one summary."""
    fell = ' (fell)' if s['fallen'] else ''
    return (f'{s["walked_s"]:.0f} s{fell}, {100 * s["cop_err_median_m"]:.2f}/'
            f'{100 * s["cop_err_p95_m"]:.2f} cm, {100 * s["transducer_valid_frac"]:.0f} %, '
            f'{s["no_force_ticks"]}')


def main() -> None:
    """Run the variants, write the tables."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--seconds', type=float, default=20.0)
    ap.add_argument('--jobs', type=int, default=2)
    ap.add_argument('--out', default='docs/bench/zmp_law.md')
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        jobs = [(n, o, args.seconds, str(Path(tmp) / f'v{i}')) for i, (n, o) in
                enumerate(VARIANTS)]
        with ProcessPoolExecutor(args.jobs) as ex:
            results = list(ex.map(case, jobs))
    lines = ['# The ZMP law inside the triangle A, B, C (issue 8, contact)', '',
             f'`python bench/bench_zmp_law.py --seconds {args.seconds:g}`: each variant is '
             'config/gait.yaml with the keys shown, synthesized and walked by the reference loop '
             '(lock-step, 500 Hz). Cells: walked, CoP against the law in measured single support '
             '(median/p95), transducer method valid (all three pads >= 10 N) in single support, '
             'ticks without ground force.', '',
             '| variant | psi deg | transducer | none | 5 ms delay, 60 s | 100 Hz | plant x1.1 '
             '+ estimate, 30 s | +10 N / +15 N pushes survived (of 4) |',
             '|---|---|---|---|---|---|---|---|']
    for r in results:
        psi = '-'.join(f'{x:.1f}' for x in r['psi']) if r['psi'] else ''
        keys = ', '.join(f'{k} {v:g}' for k, v in r['over'].items()) or 'the shipped file'
        lines.append(f'| {r["name"]} ({keys}) | {psi} | {fmt(r["transducer"])} | '
                     f'{fmt(r["none"])} | {fmt(r["delay"])} | {fmt(r["100hz"])} | '
                     f'{fmt(r["heavy"])} | {r["pushes"][10.0]} / {r["pushes"][15.0]} |')
    lines += ['', 'Where single support loses the transducer method (transducer path): per tenth '
              'of the half step from the programmed landing, the share of measured single '
              'support, and in it the share with A, or with B or C, under 10 N.', '',
              '| tau (T/2) | '
              + ' | '.join(r['name'].split(' (')[0].split(':')[0] for r in results) + ' |',
              '|---' * (len(results) + 1) + '|']
    for k in range(10):
        cells = [f'SS {p[k][0]:.2f}: A {p[k][1]:.2f}, B/C {p[k][2]:.2f}'
                 for p in (r['phases'] for r in results)]
        lines.append(f'| {k / 10:.1f} | ' + ' | '.join(cells) + ' |')
    lines += ['', 'The landing heel pad A of the program, height above the ground [mm] before '
              'the programmed heel strike (Plant.reset_from_synergy at T/2 + t, no settling): '
              'it approaches the ground tangentially, so a fraction of a millimetre of height '
              'error in the plant moves the measured touchdown by tens of milliseconds.', '',
              '| variant | ' + ' | '.join(f'{ms} ms' for ms in APPROACH_MS) + ' |',
              '|---' * (len(APPROACH_MS) + 1) + '|']
    for r in results:
        lines.append(f'| {r["name"].split(" (")[0]} | '
                     + ' | '.join(f'{h:.2f}' for h in r['approach']) + ' |')
    lines += ['', 'The same heel pad in the plant (the reference loop, transducer path, 6 s): '
              'its height [mm] at those times before, and at, the programmed heel strike, '
              'the mean over the strikes after the first second. The plant\'s landing heel is '
              'millimetres high where the program has it grazing the ground, so it lands late.',
              '', '| variant | ' + ' | '.join(f'{ms} ms' for ms in APPROACH_MS) + ' | 0 ms |',
              '|---' * (len(APPROACH_MS) + 2) + '|']
    for r in results:
        lines.append(f'| {r["name"].split(" (")[0]} | '
                     + ' | '.join(f'{h:.2f}' for h in r['walked_heel']) + ' |')
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text('\n'.join(lines) + '\n')
    print('\n'.join(lines))
    print(f'wrote {args.out}')


if __name__ == '__main__':
    main()
