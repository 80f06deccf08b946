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

"""Benchmark: why the landing heel is high at its programmed strike, and the method's bound.

For the shipped level synergy: (1) what the program allows the transducer method at most
(blocks.transducer.planned_validity: the anchor flat, and all three planned pad forces at
10 N or more, as shares of the program's single support); (2) the reference loop (lock-step,
500 Hz, 12 s, compensation none and transducer) with Plant.step wrapped to keep the state
after every tick: at each programmed heel strike after the first second the landing heel pad's
height against the program's (the program placed by Plant.reset_from_synergy with settling),
and how much of it each part of the state explains: the measured state with one part put back
to the program's (the pelvis position, the pelvis orientation, each joint); the pelvis pitch
error; (3) the rear foot's ankle (the stance leg of the step that ends): tracking error,
torque and planned load, and the rear foot's pad forces, at times before the strike;
(4) the program's own tipping xi° and what the gyro path (eq. 25) does with and without it.
Writes docs/bench/landing.md (or --out).  Usage (about 12 s on 2 cores):

    python bench/bench_landing.py [--synergy out/synergy/level/synergy.npz] [--seconds 12]
"""

import argparse
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
import sys

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

BEFORE_MS = (-200, -100, -60, -40, -20, 0)


def walk(args: tuple) -> dict:
    """Walk the synergy with the state recorded per tick; return the landing figures."""
    path, seconds, compensation = args
    import mujoco
    from scipy.spatial.transform import Rotation

    from biped_control.plant import simulation
    from biped_control.blocks.program import LoadFeedforward
    from biped_control.plant.model import BipedModel, COORDS
    from biped_control.run import control_loop as cl
    from biped_control.synergy_file import Synergy
    syn = Synergy.load(path)
    states = []
    step = simulation.Plant.step

    def recording(self, torques, n_substeps=1):
        step(self, torques, n_substeps)
        states.append(self.data.qpos.copy())
    simulation.Plant.step = recording
    try:
        res = cl.run(syn, seconds, compensation=compensation)
    finally:
        simulation.Plant.step = step
    kin = simulation.Plant(BipedModel())
    m, d = kin.model, kin.data
    joints = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j) for j in range(1, m.njnt)]
    parts = {'pelvis position': [0, 1, 2], 'pelvis orientation': [3, 4, 5, 6]}
    parts.update({n: [int(m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n)])]
                  for n in joints})

    def heel(qpos, pad):
        d.qpos[:] = qpos
        mujoco.mj_kinematics(m, d)
        return float(d.geom_xpos[kin._pad_geoms[pad], 2]) - kin.pad_radius

    def pitch(qpos):
        w, x, y, z = qpos[3:7]
        return float(Rotation.from_quat([x, y, z, w]).as_euler('ZYX', degrees=True)[1])
    t, half, dt = res['t'], syn.period / 2, res['control_dt']
    planned = LoadFeedforward(syn)          # the loads K_j carries (F_L, eq. 28's drives)
    out = {'compensation': compensation, 'strike': {}, 'rear': {}}
    strikes = [k for k in range(int(1.0 / half) + 1, int(t[-1] / half))]
    for ms in BEFORE_MS:
        rise, pel, contrib, rear = [], [], {p: [] for p in parts}, []
        for k in strikes:
            i = int(np.argmin(np.abs(t - (k * half + ms / 1000.0))))
            land, rear_side = ('r', 'l') if k % 2 else ('l', 'r')
            pad = 3 if land == 'r' else 0
            kin.reset_from_synergy(syn, float(t[i]) + dt, settle=True)   # the tick's end
            qp, qm = d.qpos.copy(), states[i]
            hm = heel(qm, pad)
            rise.append(hm - heel(qp, pad))
            pel.append(pitch(qm) - pitch(qp))
            for p, idx in parts.items():
                q = qm.copy()
                q[idx] = qp[idx]
                contrib[p].append(hm - heel(q, pad))
            ja = COORDS.index(f'{rear_side}_ankle_pitch')
            f = res['forces'][i][(0 if rear_side == 'l' else 3):][:3]
            rear.append((np.degrees(res['q'][i, ja] - res['q_ref'][i, ja]), res['torques'][i, ja],
                         planned.loads(float(t[i]) + dt)[0][ja], *f))
        out['strike'][ms] = {'rise_mm': 1000 * float(np.mean(rise)),
                             'pelvis_pitch_deg': float(np.mean(pel)),
                             'parts_mm': {p: 1000 * float(np.mean(v)) for p, v in contrib.items()}}
        out['rear'][ms] = [float(v) for v in np.mean(rear, axis=0)]
    out['summary'] = cl.summarize(res, settle=2.0)
    return out


def programmed_tipping(path: str) -> dict:
    """Return the program's own tipping and what the gyro path does without it.

    xi° (compensation.nominal_tipping) by contact phase; the largest compensating moment
    (gain 0.3, eq. 25 as printed) on the program in the heel and toe phases with xi° and with
    xi° = 0 (the plant placed on the program at every 5th sample); and the fall time of the
    reference loop with the gyro path in each case, and with ``deviations='tipping'``.
    """
    from biped_control.blocks import compensation as comp
    from biped_control.blocks.program import FunctionGenerators
    from biped_control.plant.model import BipedModel
    from biped_control.plant.simulation import Plant
    from biped_control.run import control_loop as cl
    from biped_control.synergy_file import CONTACT_CODES, Synergy
    syn = Synergy.load(path)
    g, fg, plant = comp.GyroCompensation(syn), FunctionGenerators(syn), Plant(BipedModel())
    xi, _ = g.nominal_tipping()
    codes = syn.contact[:, 0]
    out = {'xi_deg': {name: [float(np.degrees(xi[codes == c, 0]).min()),
                             float(np.degrees(xi[codes == c, 0]).max())]
                      for name, c in (('heel', CONTACT_CODES['heel']),
                                      ('sole', CONTACT_CODES['sole']),
                                      ('toe', CONTACT_CODES['toe']))}}
    zero = comp.GyroCompensation(syn)
    zero._nominal = (np.zeros_like(xi), np.zeros_like(xi))
    with_nom, without = [], []
    for k in range(0, len(syn.t), 5):
        if int(codes[k]) not in (CONTACT_CODES['heel'], CONTACT_CODES['toe']):
            continue
        t = float(syn.t[k])
        plant.reset_from_synergy(syn, t, settle=False)
        q, dq = plant.joint_state()
        gyro, _, quat = plant.imu()
        a = fg.anchor(t)
        with_nom.append(np.abs(g.moments(t, a, q, dq, gyro, quat, fg, t)).max())
        without.append(np.abs(zero.moments(t, a, q, dq, gyro, quat, fg, t)).max())
    out['dM_max_Nm'] = {'with': float(np.max(with_nom)), 'without': float(np.max(without)),
                        'without_median': float(np.median(without))}
    walks = {'both': cl.run(syn, 10.0, compensation='gyro')['t_fall']}
    keep = comp.GyroCompensation.nominal_tipping
    comp.GyroCompensation.nominal_tipping = lambda self: (np.zeros((len(syn.t), 2)),) * 2
    try:
        walks['both, xi° = 0'] = cl.run(syn, 10.0, compensation='gyro')['t_fall']
    finally:
        comp.GyroCompensation.nominal_tipping = keep
    walks['tipping'] = cl.run(syn, 10.0, compensation='gyro', comp_params=comp.CompensationParams(
        deviations='tipping'))['t_fall']
    out['t_fall_s'] = {k: float(v) for k, v in walks.items()}
    return out


def main() -> None:
    """Write the tables."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--synergy', default='out/synergy/level/synergy.npz')
    ap.add_argument('--seconds', type=float, default=12.0)
    ap.add_argument('--out', default='docs/bench/landing.md')
    args = ap.parse_args()
    from biped_control.blocks.transducer import planned_validity
    from biped_control.plant.model import BipedModel
    from biped_control.synergy_file import Synergy
    bound = planned_validity(Synergy.load(args.synergy), BipedModel())
    with ProcessPoolExecutor(2) as ex:
        tip = ex.submit(programmed_tipping, args.synergy)
        runs = list(ex.map(walk, [(args.synergy, args.seconds, c)
                                  for c in ('none', 'transducer')]))
        tip = tip.result()
    lines = ['# The landing heel, the transducer method\'s bound, the programmed tipping',
             '',
             f'`python bench/bench_landing.py --seconds {args.seconds:g}` on `{args.synergy}` '
             '(the reference loop, lock-step, 500 Hz).', '',
             '## What the program allows the transducer method', '',
             f'Single support is {100 * bound["single_support"]:.1f} % of the period. In it '
             f'the anchor foot is flat in {100 * bound["single_support_flat"]:.1f} % and the '
             'program plans all three pad forces at 10 N or more in '
             f'{100 * bound["transducer_valid_planned"]:.1f} % '
             '(blocks.transducer.planned_validity). The first share bounds what any law can '
             'reach with this timing of foot flat and heel off; the second is what a plant '
             'walking this program exactly would measure.', '']
    for r in runs:
        s = r['summary']
        lines += [f'## Compensation {r["compensation"]}', '',
                  f'Measured over {s["walked_s"]:.0f} s: CoP against the law median '
                  f'{100 * s["cop_err_median_m"]:.2f} cm, p95 {100 * s["cop_err_p95_m"]:.2f} '
                  f'cm; transducer method valid in {100 * s["transducer_valid_frac"]:.0f} % of '
                  'measured single support.', '',
                  'The landing heel pad against the program at the programmed strike k T/2 + '
                  't [mm], the pelvis pitch error [deg], and the part of the rise that each '
                  'part of the state explains (the rise minus the rise with that part put back '
                  'to the program\'s; parts under 0.05 mm left out):', '',
                  '| t ms | heel rise mm | pelvis pitch error deg | parts mm |',
                  '|---|---|---|---|']
        for ms in BEFORE_MS:
            v = r['strike'][ms]
            parts = ', '.join(f'{p} {x:+.2f}' for p, x in v['parts_mm'].items()
                              if abs(x) >= 0.05)
            lines.append(f'| {ms} | {v["rise_mm"]:.2f} | {v["pelvis_pitch_deg"]:+.3f} | '
                         f'{parts} |')
        lines += ['', 'The rear foot (the stance foot of the step that ends at the strike): '
                  'its ankle\'s tracking error, its torque and the planned load, and its pads\' '
                  'forces:', '', '| t ms | ankle error deg | ankle torque N m | planned N m | '
                  'A, B, C N |', '|---|---|---|---|---|']
        for ms in BEFORE_MS:
            e, tq, fl, fa, fb, fc = r['rear'][ms]
            lines.append(f'| {ms} | {e:+.3f} | {tq:.1f} | {fl:.1f} | {fa:.0f}, {fb:.0f}, '
                         f'{fc:.0f} |')
        lines.append('')
    fall = ', '.join(f'{k}: ' + ('upright' if v != v else f'falls at {v:.2f} s')
                     for k, v in tip['t_fall_s'].items())
    lines += ['## The program\'s own tipping and the gyro path', '',
              'The anchor foot\'s tipping xi_s that the IMU reads on the program '
              '(compensation.nominal_tipping), by contact phase [deg]: '
              + ', '.join(f'{k} {a:+.2f} to {b:+.2f}' for k, (a, b) in tip['xi_deg'].items())
              + '. The largest compensating moment of the gyro path (eq. 25 as printed, gain '
              f'0.3) on the program in the heel and toe phases: {tip["dM_max_Nm"]["with"]:.1e} '
              f'N m against the program\'s tipping, {tip["dM_max_Nm"]["without"]:.0f} N m '
              f'(median {tip["dM_max_Nm"]["without_median"]:.0f}) against xi° = 0. The '
              f'reference loop with the gyro path, 10 s: {fall}.', '']
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text('\n'.join(lines))
    print('\n'.join(lines))
    print(f'wrote {args.out}')


if __name__ == '__main__':
    main()
