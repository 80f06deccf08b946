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

"""Benchmark: the stance ankle's net stiffness, and a stiffer stance ankle (``stance_gain``).

The centre of pressure lags the ZMP law and the heel lands late (docs/bench/landing.md);
the stance ankle, which holds the body, has little net stiffness: its servo gain ``kp``
against the gravity stiffness ``m g h`` of the body above it (h: the height of the centre of
mass above the stance ankle).  Is that the cause, and does a stiffer stance ankle help?
This script (1) computes both from the shipped level synergy
(the plant placed in the program's state at mid single support, the ankle's ``kp`` from
``make_servo_params``), (2) measures, in the reference loop's lock-step record, the stance
ankle's tracking error, its torque against the planned load and the CoP against the law in
mid single support, and (3) walks the reference loop with ``stance_gain`` (the ankles'
feedback gain raised to that multiple of kp in proportion to their foot's share of the
measured ground force: blocks.servo.stance_command) in lock-step with the transducer path,
with 5 ms of sensor delay (with and without the position error taken against the program
at the reading's time, program_at_reading), without compensation, and at 200 and 100 Hz,
60 s each; with --pushes also the largest trunk pushes survived.  Writes
docs/bench/stance_gain.md (or --out).  Usage (about 3 min on 2 cores, 10 with --pushes):

    python bench/bench_stance_gain.py [--synergy out/synergy/level/synergy.npz] \
        [--seconds 60] [--pushes]
"""

import argparse
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
import sys

import mujoco
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_closed_loop import landing_figures  # noqa: E402
from biped_control.blocks.program import (FunctionGenerators, LoadFeedforward,  # noqa: E402
                                          make_servo_params)
from biped_control.blocks.transducer import measured_support  # noqa: E402
from biped_control.plant.model import BipedModel, COORDS  # noqa: E402
from biped_control.plant.simulation import Plant  # noqa: E402
from biped_control.run import control_loop as cl  # noqa: E402
from biped_control.synergy_file import CONTACT_NAMES, Synergy  # noqa: E402
from biped_control.synthesis.zmp import ZmpDynamics  # noqa: E402

GAINS = (1.0, 2.0, 3.0)
#: (label, compensation, run() options)
CASES = (('transducer, lock-step', 'transducer', {}),
         ('transducer, 5 ms delay', 'transducer', {'sensor_delay': 0.005}),
         ('transducer, 5 ms delay, program at the reading', 'transducer',
          {'sensor_delay': 0.005, 'program_at_reading': True}),
         ('none, lock-step', 'none', {}),
         ('none, 5 ms delay, program at the reading', 'none',
          {'sensor_delay': 0.005, 'program_at_reading': True}),
         ('transducer, 200 Hz', 'transducer', {'control_dt': 0.005}),
         ('transducer, 100 Hz', 'transducer', {'control_dt': 0.01}))
PUSH_MODES = ('none', 'transducer', 'auto')
SWEEP_STEP, SWEEP_MAX = 6.25, 200.0


def gravity_stiffness(syn: Synergy, bm: BipedModel, phase: float = 0.25) -> dict:
    """Return m g h about the anchor's ankle at ``phase`` of the half step, and the masses."""
    t = phase * 0.5 * syn.period
    plant = Plant(bm)
    plant.reset_from_synergy(syn, t)
    m, d = plant.model, plant.data
    mujoco.mj_forward(m, d)
    side = FunctionGenerators(syn).anchor(t)
    jid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f'{side}_ankle_pitch')
    ankle = d.xanchor[jid]
    foot = m.jnt_bodyid[jid]
    mass = float(np.sum(m.body_mass[1:]))
    # the centre of mass of everything but the stance foot, above its ankle
    others = [b for b in range(1, m.nbody) if b != foot]
    mo = float(np.sum(m.body_mass[others]))
    com = np.sum(m.body_mass[others, None] * d.xipos[others], axis=0) / mo
    h = float(com[2] - ankle[2])
    return {'mass': mass, 'mass_above': mo, 'h': h,
            'mgh': mo * float(np.linalg.norm(m.opt.gravity)) * h, 'side': side}


def stance_ankle_profile(syn: Synergy, res: dict, bins=np.arange(0.2, 0.9, 0.1)) -> list:
    """Return the stance ankle and the CoP per tenth of the half step.

    Rows (phase, the stance ankle's error phi_j - phi [deg], its torque and planned load
    [N m], the CoP minus the law along x [cm]) over measured single support after 2 s.
    """
    ff = LoadFeedforward(syn, 0.0)
    t, ka = res['t'], res['anchor']
    half = 0.5 * syn.period
    ph = (t % half) / half
    single = measured_support(res['forces'])['single'] & (t > 2.0)
    dx = res['zmp'][:, 0] - res['zmp_ref'][:, 0]
    rows = []
    for a in bins:
        idx = np.where(single & (ph >= a) & (ph < a + 0.1) & np.isfinite(dx))[0]
        if not len(idx):
            continue
        j = 3 * ka[idx]                                   # the anchor's ankle (COORDS)
        err = res['q_ref'][idx, j] - res['q'][idx, j]
        tq = res['torques'][idx, j]
        plan = np.array([ff.loads(float(t[i]))[0][3 * ka[i]] for i in idx])
        rows.append((float(a), float(np.degrees(err.mean())), float(tq.mean()),
                     float(plan.mean()), float(100 * dx[idx].mean())))
    return rows


def com_profile(synergy: str, gain: float, seconds: float = 8.0,
                bins=np.arange(0.0, 1.0, 0.1)) -> list:
    """Return the plant's centre of mass against the program's per tenth of the half step.

    Rows (phase, position error mm, velocity error mm/s) along the anchor foot (x in its
    frame), from 3 s to the end of a lock-step walk with the transducer path (or to half a
    second before its fall).  Plant.step is
    wrapped to read the plant's CoM (mj_subtreeVel) before each tick's step; the program's
    is the synergy placed by ZmpDynamics.place on its anchor, as the synthesis placed it.
    """
    syn = Synergy.load(synergy)
    bm = BipedModel()
    seen = []
    step = Plant.step

    def wrapped(self, tq, n=1):
        mujoco.mj_subtreeVel(self.model, self.data)
        seen.append((self.data.subtree_com[0].copy(), self.data.subtree_linvel[0].copy(),
                     {sd: self.sole_pose(sd) for sd in 'lr'}))
        return step(self, tq, n)

    Plant.step = wrapped
    try:
        res = cl.run(syn, seconds, compensation='transducer', stance_gain=gain)
    finally:
        Plant.step = step
    zd = ZmpDynamics(bm)
    fg = FunctionGenerators(syn)
    half = 0.5 * syn.period
    rows = []
    # a walk that falls ends on a tick without a step; leave its last half second out
    end = len(seen) if not res['fallen'] else int((res['t_fall'] - 0.5) / res['control_dt'])
    for k, t in enumerate(res['t'][:end]):
        if t < 3.0:
            continue
        i = fg.sample(t)
        side = fg.anchor(t)
        phi, dphi, ddphi = (np.asarray(syn.evaluate(float(t), nu=nu)) for nu in (0, 1, 2))
        zd.place(phi, dphi, ddphi, side, syn.anchor_pos[i],
                 CONTACT_NAMES.get(int(syn.contact[i, 0]), 'flat'))
        mujoco.mj_forward(zd.m, zd.data)
        mujoco.mj_subtreeVel(zd.m, zd.data)
        site = bm.sole_site[side]
        Rp = zd.data.site_xmat[site].reshape(3, 3)
        cp = Rp.T @ (zd.data.subtree_com[0] - zd.data.site_xpos[site])
        vp = Rp.T @ zd.data.subtree_linvel[0]
        com, vel, soles = seen[k]
        sole, R = soles[side]
        rows.append((t % half / half, (R.T @ (com - sole) - cp)[0], (R.T @ vel - vp)[0]))
    rows = np.array(rows)
    out = []
    for a in bins:
        m = (rows[:, 0] >= a) & (rows[:, 0] < a + 0.1)
        out.append((float(a), 1000 * float(rows[m, 1].mean()), 1000 * float(rows[m, 2].mean())))
    return out


def _walk(args):
    synergy, gain, label, mode, kw, seconds = args
    syn = Synergy.load(synergy)
    res = cl.run(syn, seconds, compensation=mode, stance_gain=gain, **kw)
    s = cl.summarize(res, settle=1.0)
    lf = landing_figures(res, syn, 9.81 * BipedModel().params.body_mass)
    prof = stance_ankle_profile(syn, res) if label == CASES[0][0] else None
    return (gain, label), {'walked_s': s['walked_s'], 'cop': (s['cop_err_median_m'],
                                                              s['cop_err_p95_m']),
                           'nf': s['no_force_ticks'], 'valid': s['transducer_valid_frac'],
                           'rms': s['rms_all_deg'], 'heading': s['heading_deg'],
                           'landing_ms': lf['landing_delay_ms'], 'profile': prof}


def _push_cell(args):
    """Return the largest push of a monotone sweep below which every step survived 3 s."""
    synergy, gain, mode, t_push, direction = args
    syn = Synergy.load(synergy)
    f = SWEEP_STEP
    while f <= SWEEP_MAX:
        res = cl.run(syn, t_push + 3.0, compensation=mode, stance_gain=gain,
                     push=cl.Push(t_push, 'trunk', (f * direction[0], f * direction[1], 0.0),
                                  0.1))
        if res['fallen']:
            break
        f += SWEEP_STEP
    return f - SWEEP_STEP


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--synergy', default='out/synergy/level/synergy.npz')
    ap.add_argument('--seconds', type=float, default=60.0)
    ap.add_argument('--out', default='docs/bench/stance_gain.md')
    ap.add_argument('--workers', type=int, default=2)
    ap.add_argument('--pushes', action='store_true',
                    help='also the push sweeps (about 6 more minutes)')
    a = ap.parse_args(argv)
    syn = Synergy.load(a.synergy)
    bm = BipedModel()
    g = gravity_stiffness(syn, bm)
    kp = float(make_servo_params(syn)[COORDS.index('l_ankle_pitch')].kp)
    jobs = [(a.synergy, gain, label, mode, kw, a.seconds) for gain in GAINS
            for label, mode, kw in CASES]
    half = 0.5 * syn.period
    cells = [(a.synergy, gain, mode, 2.0 + k * half / 4, d) for gain in GAINS
             for mode in PUSH_MODES for d in ((1.0, 0.0), (0.0, 1.0)) for k in range(4)]
    with ProcessPoolExecutor(a.workers) as ex:
        res = dict(ex.map(_walk, jobs))
        coms = dict(zip((1.0, 3.0), ex.map(com_profile, [a.synergy] * 2, (1.0, 3.0))))
        pushes = list(ex.map(_push_cell, cells)) if a.pushes else None
    cmd = f'python bench/bench_stance_gain.py --seconds {a.seconds:g}' + \
        (' --pushes' if a.pushes else '')
    L = ['# The stance ankle\'s net stiffness, and a stiffer stance ankle', '',
         f'`{cmd}` on `{a.synergy}` (the reference loop, 500 Hz).', '',
         '## The stance ankle against gravity', '',
         f'The ankle drive\'s gain: kp = {kp:.0f} N m/rad (make_servo_params: 6 Hz on the '
         'geometric mean of its stance and swing inertia). The body above the stance ankle '
         f'at a quarter of the half step: {g["mass_above"]:.1f} kg, its centre of mass '
         f'{100 * g["h"]:.1f} cm above the ankle, so m g h = {g["mgh"]:.0f} N m/rad. The net '
         f'stiffness of the stance ankle is kp - m g h = {kp - g["mgh"]:.0f} N m/rad: a '
         f'disturbance moment D leaves the ankle D / {kp - g["mgh"]:.0f} rad off its program '
         f'and its torque {kp / (kp - g["mgh"]):.1f} D off the planned load; the centre of '
         'pressure moves by that torque over the vertical force.', '',
         '## The stance ankle in mid single support (stance_gain 1, transducer, lock-step)', '',
         'Per tenth of the half step (measured single support after 2 s): the stance ankle\'s '
         'error phi_j - phi, its torque and the planned load, the CoP minus the law along the '
         'walk.', '']
    for gain in GAINS:
        prof = res[(gain, CASES[0][0])]['profile']
        L += [f'stance_gain {gain:g}:', '', '| phase | ankle error deg | torque N m | '
              'planned N m | CoP - law, x cm |', '|---|---|---|---|---|']
        L += [f'| {p:.1f} | {e:+.3f} | {tq:.1f} | {pl:.1f} | {dx:+.2f} |'
              for p, e, tq, pl, dx in prof]
        L.append('')
    L += ['## The centre of mass against the program', '',
          'Transducer path, lock-step, 3-8 s (or to 0.5 s before a fall): the plant\'s centre '
          'of mass minus the program\'s, '
          'along the anchor foot, per tenth of the half step (blocks of the time since the '
          'programmed anchor switch; the first two hold the late landing, where the foot '
          'called anchor is still in the air).', '',
          '| phase | gain 1: position mm | velocity mm/s | gain 3: position mm | velocity mm/s |',
          '|---|---|---|---|---|']
    L += [f'| {p:.1f} | {x1:+.1f} | {v1:+.1f} | {x3:+.1f} | {v3:+.1f} |'
          for (p, x1, v1), (_, x3, v3) in zip(coms[1.0], coms[3.0])]
    L.append('')
    L += ['## Walks with stance_gain', '',
          f'{a.seconds:g} s each: walked, CoP against the law (median / p95, measured single '
          'support), ticks without ground force, transducer method valid, RMS tracking, '
          'heading at the end, and the median delay from the programmed anchor switch to the '
          'new anchor foot carrying 2 % of the weight.', '',
          '| stance_gain | case | walked s | CoP cm | no-force ticks | valid | RMS deg | '
          'heading deg | landing ms |', '|---|---|---|---|---|---|---|---|---|']
    for gain in GAINS:
        for label, _, _ in CASES:
            r = res[(gain, label)]
            L.append(f'| {gain:g} | {label} | {r["walked_s"]:.1f} | '
                     f'{100 * r["cop"][0]:.2f} / {100 * r["cop"][1]:.2f} | {r["nf"]} | '
                     f'{100 * r["valid"]:.0f} % | {r["rms"]:.3f} | {r["heading"]:.1f} | '
                     f'{r["landing_ms"]:.0f} |')
    if pushes is not None:
        L += ['', '## Pushes', '',
              'The largest trunk push survived (N, 0.1 s, upright 3 s later; a monotone sweep '
              f'in {SWEEP_STEP:g} N steps) at four phases of the step from 2 s, and the sums '
              'against feedforward alone (none) with stance_gain 1.', '',
              '| stance_gain | mode | sagittal | lateral | sums: sagittal, lateral, both '
              '(against none, stance_gain 1) |', '|---|---|---|---|---|']
        base = None
        for k, (gain, mode) in enumerate((g_, m_) for g_ in GAINS for m_ in PUSH_MODES):
            sag, lat = pushes[8 * k:8 * k + 4], pushes[8 * k + 4:8 * k + 8]
            if base is None:
                base = (sum(sag), sum(lat))
            L.append(f'| {gain:g} | {mode} | {" / ".join(f"{x:g}" for x in sag)} | '
                     f'{" / ".join(f"{x:g}" for x in lat)} | {sum(sag) / base[0]:.1f}x, '
                     f'{sum(lat) / base[1]:.1f}x, {(sum(sag) + sum(lat)) / sum(base):.1f}x |')
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text('\n'.join(L) + '\n')
    print('\n'.join(L))
    return 0


if __name__ == '__main__':
    sys.exit(main())
