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

"""Benchmark: which transducer pad unloads in single support, and the ticks without force.

The reference loop (biped_control.run.control_loop.run, lock-step, 500 Hz) on the shipped level
synergy with the transducer path, Plant.step wrapped to read the pads after every physics step:

1. per tenth of the half step, over the ticks of measured single support after 2 s: the
   stance foot's pad forces (median; A the heel, the toe pads named outer and inner: B is the
   left foot's outer pad, C the right foot's), the share of ticks in which each carries less
   than the transducer method's 10 N, and the share in which the method is valid;
2. the centre of pressure against the ZMP that the plant's own motion requires (inverse
   dynamics of its q, q', q'' on the contact-free model), and against the law, per tenth,
   with the stance ankle's angle error and its torque against the synergy's nominal load;
3. every tick without ground force, at the resolution of the physics step: the time since the
   programmed heel strike, the pad that carried the foot the step before, its force before and
   after, and the height of its sphere above the ground at the tick (MuJoCo's geom distance).

4. with ``--torsional`` values: the same walk with the pads' torsional friction set to each,
   with ``--cones`` CONE:IMPRATIO pairs with MuJoCo's friction cone and the ratio of the
   friction constraints' impedance to the normal one's set to each (a soft friction
   constraint lets a loaded pad creep along the ground; the slip column measures it),
   and with ``--stiffer`` factors with the contacts that many times stiffer (the plant's
   MuJoCo model edited after it is built, so the synergy made for the shipped biped still
   applies: the synthesis does not depend on the contact), the centre of pressure against the
   law (and in foot flat), the transducer method's validity, the ticks without ground force
   and the heading after the walk.  A foot standing on one pad turns on it when the moment
   about the normal that the motion needs exceeds this friction times the pad's force.

Writes docs/bench/contact.md (or --out).  Usage (about 30 s, and 25 s per variant):

    python bench/bench_contact.py [--synergy out/synergy/level/synergy.npz] [--seconds 12]
        [--torsional 0.005 0.01 0.02 0.05] [--stiffer 2 5]
        [--cones pyramidal:1 elliptic:1 elliptic:3 elliptic:10]
"""

import argparse
from pathlib import Path
import sys

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from biped_control.blocks.transducer import (LOAD_THRESHOLD, measured_support,  # noqa: E402
                                             planned_pad_forces)
from biped_control.blocks.program import LoadProgram  # noqa: E402
from biped_control.params import FRICTION_CONES  # noqa: E402
from biped_control.plant import simulation  # noqa: E402
from biped_control.plant.model import BipedModel, COORDS, SIDES, TRANSDUCERS  # noqa: E402
from biped_control.run import control_loop as cl  # noqa: E402
from biped_control.synergy_file import Synergy  # noqa: E402


def walk(path: str, seconds: float) -> tuple:
    """Walk with the transducer path.

    Returns (synergy, the loop's record, and per physics step: times, pad forces, pad
    heights above the ground, the ZMP the motion requires).
    """
    import mujoco
    syn = Synergy.load(path)
    steps = []
    step = simulation.Plant.step
    bm = BipedModel()
    am = bm.analysis                        # the same bodies, no contacts, no constraints
    ad = mujoco.MjData(am)
    ground = mujoco.mj_name2id(bm.model, mujoco.mjtObj.mjOBJ_GEOM, 'ground')
    pads = [bm.pad_geom[(sd, nm)] for sd in SIDES for nm in TRANSDUCERS]   # the plant's too
    ft = np.zeros(6)

    def recording(self, torques, n_substeps=1):
        m = self.model
        for _ in range(int(n_substeps)):
            step(self, torques, 1)
            f = self.transducer_forces()           # brings the derived quantities up to date
            h = [mujoco.mj_geomDistance(m, self.data, g, ground, 0.01, ft) for g in pads]
            steps.append((float(self.data.time), f, np.array(h), id_zmp(self.data)))

    def id_zmp(d) -> np.ndarray:
        """Return the ZMP on z = 0 that the plant's own motion (q, q', q'') requires.

        Inverse dynamics on the contact-free model: the free joint's force is the ground
        reaction the motion needs (as synthesis.zmp.ZmpDynamics.zmp_point computes it).
        """
        ad.qpos[:], ad.qvel[:], ad.qacc[:] = d.qpos, d.qvel, d.qacc
        mujoco.mj_inverse(am, ad)
        F = ad.qfrc_inverse[0:3]
        MO = ad.xmat[1].reshape(3, 3) @ ad.qfrc_inverse[3:6] + np.cross(ad.qpos[0:3], F)
        if not F[2] > 1.0:
            return np.full(2, np.nan)
        return np.array([-MO[1] / F[2], MO[0] / F[2]])
    simulation.Plant.step = recording
    try:
        res = cl.run(syn, seconds, compensation='transducer')
    finally:
        simulation.Plant.step = step
    t = np.array([s[0] for s in steps])
    return (syn, res, t, np.array([s[1] for s in steps]), np.array([s[2] for s in steps]),
            np.array([s[3] for s in steps]))


def contact_sweep(path: str, seconds: float, variants) -> list:
    """Return the table rows of walks with the plant's contact edited by each of ``variants``.

    ``variants``: (label, edit) pairs; ``edit(model)`` changes the plant's MuJoCo model after
    it is built (the synergy made for the shipped biped still applies: the synthesis does not
    depend on the contact).  The slip column: the horizontal speed of the ground point of every
    pad carrying more than 50 N, at every physics step after 2 s (Plant.contact_slip).
    """
    syn = Synergy.load(path)
    h = syn.period / 2
    rows = ['| contact | CoP median, p95 cm | foot flat (0.3-0.7): x, y outward cm | '
            'transducer valid | ticks without force | heading deg | loaded pads\' slip: '
            'median, p95 mm/s |',
            '|---|---|---|---|---|---|---|']
    step = simulation.Plant.step
    for label, edit in variants:
        bm = BipedModel()
        edit(bm.model)
        slip = []

        def recording(self, torques, n_substeps=1):
            for _ in range(int(n_substeps)):
                step(self, torques, 1)
                if self.data.time > 2.0:
                    v = self.contact_slip()
                    slip.extend(v[self.transducer_forces() > 50.0])
        simulation.Plant.step = recording
        try:
            res = cl.run(syn, seconds, compensation='transducer', bm=bm)
        finally:
            simulation.Plant.step = step
        sm = cl.summarize(res, settle=2.0)
        ms = measured_support(res['forces'])
        keep = (res['t'] > 2.0) & ms['single']
        valid = np.sum(ms['valid'][keep]) / max(1, keep.sum())
        phase = (res['t'] % h) / h
        d = res['zmp'][:, :2] - res['zmp_ref'][:, :2]
        flat = keep & (phase >= 0.3) & (phase < 0.8) & np.all(np.isfinite(d), axis=1)
        out = np.where(ms['stance'] == 0, 1.0, -1.0)
        rows.append(f'| {label} | {100 * sm["cop_err_median_m"]:.2f}, '
                    f'{100 * sm["cop_err_p95_m"]:.2f} | {100 * np.median(d[flat, 0]):+.2f}, '
                    f'{100 * np.median(d[flat, 1] * out[flat]):+.2f} | {100 * valid:.0f} % | '
                    f'{sm["no_force_ticks"]} | {sm["heading_deg"]:+.1f} | '
                    f'{1e3 * np.median(slip):.2f}, {1e3 * np.percentile(slip, 95):.1f} |')
        print(rows[-1], flush=True)
    return rows


def _torsional(v: float):
    def edit(model):
        model.geom_friction[:, 1] = v     # the pads' and the ground's (MuJoCo takes the max)
    return edit


def _cone(spec: str):
    """Return the edit setting MuJoCo's friction cone and impratio from 'CONE:IMPRATIO'."""
    import mujoco
    cone, ratio = spec.split(':')
    kind = {'elliptic': mujoco.mjtCone.mjCONE_ELLIPTIC,
            'pyramidal': mujoco.mjtCone.mjCONE_PYRAMIDAL}[cone]

    def edit(model):
        model.opt.cone = int(kind)
        model.opt.impratio = float(ratio)
    return edit


def _stiffer(k: float):
    def edit(model):
        model.geom_solref[:, 0] /= k      # solref's time constant: k times stiffer contacts
    return edit


def planned(syn: Synergy) -> tuple:
    """Return (phase in the half step, pads A/outer/inner) of the program's single support.

    The pad forces a plant walking the program exactly would measure
    (blocks.transducer.planned_pad_forces), the toe pads as outer and inner.
    """
    single, abc = planned_pad_forces(syn, BipedModel())
    left = np.asarray(syn.anchor, int)[single] == 0
    P = np.stack([abc[:, 0], np.where(left, abc[:, 1], abc[:, 2]),
                  np.where(left, abc[:, 2], abc[:, 1])], axis=1)
    h = syn.period / 2
    return (np.asarray(syn.t, float)[single] % h) / h, P


def main() -> None:
    """Walk, tabulate, write the markdown."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--synergy', default='out/synergy/level/synergy.npz')
    ap.add_argument('--seconds', type=float, default=12.0)
    ap.add_argument('--out', default='docs/bench/contact.md')
    ap.add_argument('--torsional', type=float, nargs='*', default=[],
                    help='also walk with these torsional frictions of the pads (m)')
    ap.add_argument('--stiffer', type=float, nargs='*', default=[],
                    help='also walk with the contacts this many times stiffer')
    ap.add_argument('--cones', nargs='*', default=[], metavar='CONE:IMPRATIO',
                    help="also walk with MuJoCo's friction cone and impratio set to each, "
                         'e.g. pyramidal:1 elliptic:1 elliptic:10')
    args = ap.parse_args()
    for spec in args.cones:
        if spec.count(':') != 1 or spec.split(':')[0] not in FRICTION_CONES:
            ap.error(f'--cones takes CONE:IMPRATIO (CONE: {" or ".join(FRICTION_CONES)}), '
                     f'got {spec!r}')
    syn, res, ts, fs, hs, zid = walk(args.synergy, args.seconds)
    t, F = res['t'], res['forces']
    h = syn.period / 2
    ms = measured_support(F)
    stance, pads = ms['stance'], ms['pads']
    # the toe pads as outer / inner: B (+y) is the left foot's outer one, C the right foot's
    outer = np.where(stance == 0, pads[:, 1], pads[:, 2])
    inner = np.where(stance == 0, pads[:, 2], pads[:, 1])
    P = np.stack([pads[:, 0], outer, inner], axis=1)
    phase = (t % h) / h
    keep = (t > 2.0) & ms['single']
    lines = ['# The transducer pads in single support, and the ticks without ground force', '',
             f'`python bench/bench_contact.py --seconds {args.seconds:g}'
             + (' --torsional ' + ' '.join(f'{v:g}' for v in args.torsional)
                if args.torsional else '')
             + (' --stiffer ' + ' '.join(f'{v:g}' for v in args.stiffer)
                if args.stiffer else '')
             + (' --cones ' + ' '.join(args.cones) if args.cones else '')
             + f'` on `{args.synergy}` '
             '(the reference loop, lock-step, 500 Hz, the transducer path; the pads read after '
             'every physics step of 1 ms).', '',
             '## Which pad unloads', '',
             'Measured single support after 2 s, per tenth of the half step (from the '
             'programmed heel strike): the stance foot\'s pad forces (median, N), the share of '
             f'ticks in which a pad carries less than {LOAD_THRESHOLD:g} N, the share in '
             'which the transducer method is valid (all three loaded).', '',
             '| phase | ticks | A, outer, inner N | under 10 N: A, outer, inner | valid | '
             'planned A, outer, inner N |',
             '|---|---|---|---|---|---|']
    ph_p, P_p = planned(syn)
    for b in range(10):
        sel = keep & (phase >= b / 10) & (phase < (b + 1) / 10)
        if not sel.any():
            lines.append(f'| {b / 10:.1f} | 0 | - | - | - |')
            continue
        med = np.median(P[sel], axis=0)
        low = np.mean(P[sel] < LOAD_THRESHOLD, axis=0)
        sp = (ph_p >= b / 10) & (ph_p < (b + 1) / 10)
        pl = ', '.join(f'{v:.0f}' for v in np.median(P_p[sp], axis=0)) if sp.any() else '-'
        lines.append(f'| {b / 10:.1f} | {int(sel.sum())} | {med[0]:.0f}, {med[1]:.0f}, '
                     f'{med[2]:.0f} | {100 * low[0]:.0f}, {100 * low[1]:.0f}, '
                     f'{100 * low[2]:.0f} % | {100 * np.mean(ms["valid"][sel]):.0f} % | {pl} |')
    # the ZMP the plant's motion requires, at the ticks (the state after the step ending there)
    at = np.clip(np.searchsorted(ts, t - 1e-9), 0, len(ts) - 1)
    zid_t = np.where((np.abs(ts[at] - t) < 1e-6)[:, None], zid[at], np.nan)
    cop, law = res['zmp'][:, :2], res['zmp_ref'][:, :2]
    ok = keep & np.all(np.isfinite(zid_t), axis=1) & np.all(np.isfinite(cop), axis=1)
    gap = np.linalg.norm(cop[ok] - zid_t[ok], axis=1)
    out = np.where(stance == 0, 1.0, -1.0)        # lateral: + outward of the stance foot
    lines += ['', f'Valid in {100 * np.sum(ms["valid"][keep]) / max(1, keep.sum()):.0f} % of '
              'the measured single support after 2 s.', '',
              '## Where the centre of pressure goes', '',
              'The pads\' centre of pressure is the ZMP that the plant\'s own motion requires '
              '(inverse dynamics of its q, q\', q\'\' on the contact-free model): they differ '
              f'by {1e3 * np.median(gap):.4f} mm (median; max {1e3 * np.max(gap):.3f} mm) over '
              f'{int(ok.sum())} ticks of single support. So the error against the law is the '
              'motion\'s, not a model\'s. Per tenth of the half step, the median of the centre of '
              'pressure minus the law (cm; x forward, y outward of the stance foot); and the '
              'stance ankle: its angle minus the program\'s (deg), its torque minus the '
              'nominal load F_L of the synergy (blocks.program.LoadProgram, N m), and that '
              'torque error over the measured vertical force (cm: the shift of the centre of '
              'pressure it makes, the foot in moment balance):', '',
              '| phase | x cm | y outward cm | stance ankle deg | torque - F_L N m | '
              'over F_z cm |', '|---|---|---|---|---|---|']
    ankle = np.where(stance == 0, COORDS.index('l_ankle_pitch'), COORDS.index('r_ankle_pitch'))
    rows = np.arange(len(t))
    err = np.degrees(res['q'][rows, ankle] - res['q_ref'][rows, ankle])
    dtau = res['torques'][rows, ankle] - LoadProgram(syn).at(t)[0][rows, ankle]
    fz = np.maximum(F.sum(axis=1), 1.0)
    for b in range(10):
        sel = ok & (phase >= b / 10) & (phase < (b + 1) / 10)
        if sel.any():
            d = cop[sel] - law[sel]
            lines.append(f'| {b / 10:.1f} | {100 * np.median(d[:, 0]):+.2f} | '
                         f'{100 * np.median(d[:, 1] * out[sel]):+.2f} | '
                         f'{np.median(err[sel]):+.3f} | {np.median(dtau[sel]):+.2f} | '
                         f'{100 * np.median(dtau[sel] / fz[sel]):+.2f} |')
    lines += ['',
              '## The ticks without ground force', '',
              'At each tick whose six pad forces are all zero: the time since the last '
              'programmed heel strike, the pad that carried the most the physics step '
              'before, its force one step before and one step after, and the height of that '
              'pad\'s sphere above the ground at the tick (negative: in the ground).', '',
              '| tick s | since the strike ms | pad | force before, after N | height um |',
              '|---|---|---|---|---|']
    names = [f'{sd}_{nm}' for sd in SIDES for nm in TRANSDUCERS]
    if not np.any(F.sum(axis=1) <= 0.0):
        lines.append('| none | | | | |')
    for k in np.where(F.sum(axis=1) <= 0.0)[0]:
        i = int(np.argmin(np.abs(ts - t[k])))
        p = int(np.argmax(fs[i - 1]))
        since = 1e3 * (t[k] - h * np.floor(t[k] / h))
        lines.append(f'| {t[k]:.3f} | {since:.0f} | {names[p]} | {fs[i - 1, p]:.0f}, '
                     f'{fs[i + 1, p]:.0f} | {1e6 * hs[i, p]:+.2f} |')
    if args.torsional or args.stiffer or args.cones:
        shipped = BipedModel().params
        variants = [(f'{spec.replace(":", ", impratio ")}'
                     + (' (shipped)' if spec == f'{shipped.cone}:{shipped.impratio:g}' else ''),
                     _cone(spec)) for spec in args.cones]
        variants += [(f'torsional friction {v:g} m'
                      + (' (shipped)' if v == shipped.torsional_friction else ''),
                      _torsional(v)) for v in args.torsional]
        variants += [(f'contacts {k:g} times stiffer', _stiffer(k)) for k in args.stiffer]
        lines += ['', '## The contact of the pads', '',
                  f'The same walk ({args.seconds:g} s, the transducer path) with the pads\' '
                  'torsional friction (config/biped.yaml `contact.torsional_friction`: the '
                  'largest moment about the normal over the normal force) set to each value, '
                  'or with the contacts stiffer (solref\'s time constant divided; the shipped '
                  'torsional friction), or with MuJoCo\'s friction cone and impratio '
                  '(`contact.cone`, `contact.impratio`): the centre of pressure against the '
                  'law by measured contact after 2 s (control_loop.summarize), its median '
                  'error in foot flat (the tenths 0.3-0.7 of the half step), the share of '
                  'measured single support in which the transducer method is valid, the ticks '
                  'without ground force, the heading at the end, how fast the loaded pads '
                  'slip.', '']
        lines += contact_sweep(args.synergy, args.seconds, variants)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text('\n'.join(lines) + '\n')
    print('\n'.join(lines))


if __name__ == '__main__':
    main()
