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

"""Benchmark: which modes of the closed loop a sensor delay destabilizes (issue 8).

A frozen-time linear analysis of the reference loop (control_loop.run, lock-step at 500 Hz,
no compensation, the shipped level gait).  States are taken every 20-30 ms from a nominal
run without delay; at each, MuJoCo's ``mjd_transitionFD`` gives the plant's one-step
linearization (contacts and the parallelogram constraints included, as the plant simulates
them), and the loop is closed around it exactly as control_loop.run closes it, with either
law: the servo's whole PD on the reading ``sensor_delay`` old, the pressure lag integrated
over the 2 ms tick, the torque held over two physics steps (``rate_loop='servo'``, the
package before); or the shipped drives, the servo's ``kp (u - phi)`` of that reading held
and the tachometer loop and lag of each drive at every physics step on the rate of the
instant (``rate_loop='drive'``).  The lifted map over one tick has the state
(plant, servo torques, the delayed readings); its largest eigenvalue modulus rho per tick
(> 1: a growing mode) and the frequency and joints of that mode are the figures.  States
where the plant's linearization itself is non-smooth (a contact forming within the finite
difference; rho of the undelayed loop above 1.05) are left out and counted.

For the whole PD law, three changes are analysed (before the rate loop moved to the drive),
and the closing simulations check whether a linear fix walks, the two laws first: joint-space
gains from the plant's contact-constrained inertia
(an oracle, ``Kp = Mc w^2``, ``Kd = 2 zeta w Mc``), and a reflected drive inertia
(armature) on the seven pitch drives.  Writes docs/bench/delay_modes.md (or --out).  Usage:

    python bench/bench_delay_modes.py [--synergy out/synergy/level/synergy.npz] [--no-sim]
"""

import argparse
import copy
import math
from pathlib import Path
import sys

import mujoco
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from biped_control.blocks import program  # noqa: E402
from biped_control.blocks.servo import ServoParams  # noqa: E402
from biped_control.plant import simulation  # noqa: E402
from biped_control.plant.model import BipedModel, COORDS  # noqa: E402
from biped_control.run import control_loop  # noqa: E402
from biped_control.synergy_file import Synergy  # noqa: E402

DT, H, TAU_A = 0.002, 0.001, 0.03


def drive_dofs(m) -> list:
    """Return the dof index of each drive's joint (COORDS order)."""
    act = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, n) for n in COORDS]
    return [int(m.jnt_dofadr[m.actuator_trnid[a, 0]]) for a in act]


def nominal_states(syn, seconds):
    """Return the plant states (qpos, qvel, torques) at every tick of a nominal run."""
    states, step = [], simulation.Plant.step

    def recording(self, tq, n=1):
        states.append((self.data.qpos.copy(), self.data.qvel.copy(), np.array(tq, float)))
        return step(self, tq, n)
    simulation.Plant.step = recording
    try:
        control_loop.run(syn, seconds, rate_loop='servo')   # the torques, held over the tick
    finally:
        simulation.Plant.step = step
    return states


class Linearized:
    """The plant's one-step linearization at one state, and the loop closed around it."""

    def __init__(self, m, state):
        """Linearize ``m`` at ``state`` (mjd_transitionFD, centred differences)."""
        d = mujoco.MjData(m)
        d.qpos[:], d.qvel[:] = state[0], state[1]
        act = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, n) for n in COORDS]
        self.dofs = drive_dofs(m)
        d.ctrl[act] = state[2]
        mujoco.mj_forward(m, d)
        nv = self.nv = m.nv
        self.A, B = np.zeros((2 * nv, 2 * nv)), np.zeros((2 * nv, m.nu))
        mujoco.mjd_transitionFD(m, d, 1e-6, True, self.A, B, None, None)
        self.B = B[:, act]
        self.C = np.zeros((16, 2 * nv))
        for j, dof in enumerate(self.dofs):
            self.C[j, dof] = self.C[8 + j, nv + dof] = 1.0

    def inertia(self) -> np.ndarray:
        """Return the drives' contact-constrained 8x8 inertia matrix, the inverse of dqacc/dtau."""
        M = np.linalg.inv(self.B[self.nv + np.array(self.dofs)] / H)
        return 0.5 * (M + M.T)

    def lifted(self, kp, kd, n_delay, at_drive=False) -> np.ndarray:
        """Return the map over one tick of (plant state, servo torques, readings 1..n_delay old).

        ``kp``, ``kd``: (8,) per-drive gains or (8, 8) matrices.  With ``at_drive`` False (the
        whole PD law in the servo, control_loop.run's ``rate_loop='servo'``) the demand is
        ``-kp y_q - kd y_dq`` on the reading ``n_delay`` physics steps old, lagged over the
        tick and the torque held; with ``at_drive`` (the shipped drives) the servo's demand
        ``-kp y_q`` of that reading is held, and at every physics step the drive lags
        ``demand - kd dq`` on the rate of that instant.
        """
        nx, ny = self.A.shape[0], 16
        nz = nx + 8 + ny * n_delay
        kp, kd = (np.diag(g) if np.ndim(g) == 1 else g for g in (kp, kd))
        Z = np.eye(nz)
        X, tau = Z[:nx], Z[nx:nx + 8]
        seq = [self.C @ X] + [Z[nx + 8 + ny * i:nx + 8 + ny * (i + 1)] for i in range(n_delay)]
        y = seq[n_delay]
        if at_drive:
            demand, decay = -kp @ y[:8], math.exp(-H / TAU_A)
        else:
            cmd = -kp @ y[:8] - kd @ y[8:]
            tau = cmd + (tau - cmd) * math.exp(-DT / TAU_A)
        for _ in range(int(round(DT / H))):
            if at_drive:
                cmd = demand - kd @ (self.C @ X)[8:]
                tau = cmd + (tau - cmd) * decay
            X = self.A @ X + self.B @ tau
            seq = [self.C @ X] + seq
        return np.vstack([X, tau] + seq[1:1 + n_delay])


def worst_mode(lins, gains, n_delay, at_drive=False):
    """Return (rho, Hz, the 3 joints that move most) of the worst mode over the states."""
    best = (0.0, 0.0, ())
    for lin in lins:
        kp, kd = gains(lin)
        w, v = np.linalg.eig(lin.lifted(kp, kd, n_delay, at_drive))
        k = int(np.argmax(np.abs(w)))
        if abs(w[k]) > best[0]:
            vel = np.abs(v[[lin.nv + d for d in lin.dofs], k])
            top = tuple(COORDS[j] for j in np.argsort(-vel)[:3])
            best = (float(abs(w[k])), abs(float(np.angle(w[k]))) / (2 * math.pi * DT), top)
    return best


def with_armature(m0, arm):
    """Return a copy of the plant model with ``arm`` [kg m^2] on the 8 drives' joints."""
    m = copy.deepcopy(m0)
    m.dof_armature[drive_dofs(m)] += arm
    return m


def simulate_armature(syn, arm, scale, zeta_scale, delay, seconds):
    """Walk the reference loop on a plant with armature; K_j carries ``arm phi''``; fall time."""
    init, loads = simulation.Plant.__init__, program.LoadFeedforward.loads

    def plant_init(self, *a, **k):
        init(self, *a, **k)
        self.model = with_armature(self.model, arm)
        self.data = mujoco.MjData(self.model)
        self.reset()

    def arm_loads(self, t):
        F, dF = loads(self, t)
        tt = self.t0 + t
        d2 = np.asarray(self.syn.evaluate(tt, nu=2))
        d3 = (np.asarray(self.syn.evaluate(tt + 1e-4, nu=2))
              - np.asarray(self.syn.evaluate(tt - 1e-4, nu=2))) / 2e-4
        return F + arm * d2, dF + arm * d3
    sp = [ServoParams(kp=p.kp * scale, kd=p.kd * scale * zeta_scale, tau_a=p.tau_a,
                      tau_max=p.tau_max) if COORDS[j] != 'frontal' else p
          for j, p in enumerate(program.make_servo_params(syn))]
    simulation.Plant.__init__, program.LoadFeedforward.loads = plant_init, arm_loads
    try:
        res = control_loop.run(syn, seconds, servo_params=sp, sensor_delay=delay,
                               rate_loop='servo')
    finally:
        simulation.Plant.__init__, program.LoadFeedforward.loads = init, loads
    return res


def simulate_oracle(syn, f_hz, zeta, delay, seconds):
    """Walk the plant with the oracle gains; return (fall time or None, first drive past 10°).

    The servo demand is ``F_L + tau_a F_L' + Mc (w^2 e + 2 zeta w e')`` on the reading
    ``delay`` old (e: the program minus the reading), lagged and saturated as the shipped
    servos; ``Mc`` the drives' inertia with the plant's active constraints (MuJoCo's
    efc rows, their regularization included) at the current state.  The second value is
    (drive, s) of the first drive whose tracking error exceeded 10 degrees, or None.
    """
    plant = simulation.Plant(BipedModel())
    m, d = plant.model, plant.data
    fg, ff = program.FunctionGenerators(syn), program.LoadFeedforward(syn)
    plant.reset_from_synergy(syn, 0.0)
    tmax = program.default_tau_max(syn)
    dofs = drive_dofs(m)
    wn, nv = 2 * math.pi * f_hz, m.nv
    decay, n_delay = math.exp(-DT / TAU_A), int(round(delay / H))
    tau = ff.loads(0.0)[0].copy()
    past = [plant.joint_state()]
    first = None
    for k in range(int(round(seconds / DT))):
        t = k * DT
        ref = fg(t)
        if first is None:
            big = np.abs(past[-1][0] - ref) > math.radians(10.0)
            if big.any():
                first = (COORDS[int(np.argmax(big))], t)
        if plant.fallen():
            return t, first
        mujoco.mj_forward(m, d)
        full = np.zeros((nv, nv))
        mujoco.mj_fullM(m, d, full)
        Mi = np.linalg.inv(full)
        rows = np.array(d.efc_state[:d.nefc]) != mujoco.mjtConstraintState.mjCNSTRSTATE_SATISFIED
        if d.nefc and rows.any():
            J = d.efc_J.reshape(d.nefc, nv)[rows]
            G = J @ Mi @ J.T + np.diag(np.array(d.efc_R[:d.nefc])[rows])
            Mi = Mi - Mi @ J.T @ np.linalg.solve(G, J @ Mi)
        Mc = np.linalg.inv(Mi[np.ix_(dofs, dofs)])
        Mc = 0.5 * (Mc + Mc.T)
        q, dq = past[max(0, len(past) - 1 - n_delay)]
        F, dF = ff.loads(t)
        cmd = F + TAU_A * dF + Mc @ (wn * wn * (ref - q) + 2 * zeta * wn * (fg(t, 1) - dq))
        tau = np.clip(cmd + (tau - cmd) * decay, -tmax, tmax)
        for _ in range(int(round(DT / H))):
            plant.step(tau, 1)
            past.append(plant.joint_state())
        del past[:-(n_delay + 1)]
    return None, first


def main() -> None:
    """Analyse the modes, write the tables."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--synergy', default='out/synergy/level/synergy.npz')
    ap.add_argument('--out', default='docs/bench/delay_modes.md')
    ap.add_argument('--no-sim', action='store_true', help='skip the closing simulations')
    args = ap.parse_args()
    syn = Synergy.load(args.synergy)
    bm = BipedModel()
    m0 = simulation.Plant(bm).model
    states = nominal_states(syn, 0.6)
    ticks = list(range(10, 300, 15))
    sp = program.make_servo_params(syn)
    kp0, kd0 = np.array([p.kp for p in sp]), np.array([p.kd for p in sp])

    def smooth(m):
        lins = [Linearized(m, states[k]) for k in ticks]
        keep = [lin for lin in lins if worst_mode([lin], lambda _: (kp0, kd0), 0)[0] < 1.05]
        return keep, len(lins) - len(keep)
    lins, dropped = smooth(m0)
    lines = ['# Which modes a sensor delay destabilizes: a frozen-time analysis (issue 8)', '',
             '`python bench/bench_delay_modes.py`: the reference loop linearized at '
             f'{len(lins)} states of the first step of the level gait ({dropped} non-smooth '
             'states left out), lock-step 500 Hz, tau_a 30 ms; rho is the largest eigenvalue '
             'modulus of the loop over one 2 ms tick (> 1: the mode grows by that factor per '
             'tick; the toppling of the biped itself is about 1.01), with the frequency of '
             'that mode and the three drives that move most in it.', '',
             '## The servo gains (6 Hz on the geometric-mean inertia, zeta 0.8), two laws', '',
             'The whole PD law on the delayed reading (`rate_loop=\'servo\'`, the package '
             'before) against the shipped drives, whose tachometer loop acts on the rate of the '
             'instant at every physics step, the servo sending `kp (u - phi) + dM` of the '
             'delayed reading (`rate_loop=\'drive\'`, blocks/servo.py).', '',
             '| sensor delay | whole PD delayed: rho | Hz | drives | rate loop at the drive: '
             'rho | Hz | drives |', '|---|---|---|---|---|---|---|']
    for nd in (0, 1, 2, 5):
        cells = []
        for at_drive in (False, True):
            r, f, top = worst_mode(lins, lambda _: (kp0, kd0), nd, at_drive)
            cells.append(f'{r:.3f} | {f:.0f} | {", ".join(top)}')
        lines.append(f'| {nd} ms | ' + ' | '.join(cells) + ' |')
        print(lines[-1], flush=True)
    lines += ['', 'The growing modes of the whole PD law with 2 ms of delay, one state of left '
              'single support '
              f'(t = {ticks[4] * DT:.2f} s):', '', '| rho | Hz | drives |', '|---|---|---|']
    lin = lins[4]
    w, v = np.linalg.eig(lin.lifted(kp0, kd0, 2))
    seen = set()
    for k in np.argsort(-np.abs(w)):
        if abs(w[k]) < 1.02 or len(seen) >= 4:
            break
        f = abs(float(np.angle(w[k]))) / (2 * math.pi * DT)
        if round(f) in seen:
            continue
        seen.add(round(f))
        vel = np.abs(v[[lin.nv + d for d in lin.dofs], k])
        lines.append(f'| {abs(w[k]):.3f} | {f:.0f} | '
                     f'{", ".join(COORDS[j] for j in np.argsort(-vel)[:3])} |')
    lines += ['', '## Changes, analysed', '',
              '| change | no delay | 2 ms | 5 ms |', '|---|---|---|---|']

    def row(name, ls, gains):
        cells = []
        for nd in (0, 2, 5):
            r, f, _ = worst_mode(ls, gains, nd)
            cells.append(f'{r:.3f} at {f:.0f} Hz')
        lines.append(f'| {name} | ' + ' | '.join(cells) + ' |')
        print(lines[-1], flush=True)
    row('shipped', lins, lambda _: (kp0, kd0))
    for f_hz, zeta in ((3.0, 1.2), (6.0, 1.2)):
        wn = 2 * math.pi * f_hz
        row(f'oracle Kp = Mc w^2, Kd = 2 zeta w Mc, {f_hz:g} Hz, zeta {zeta}', lins,
            lambda lin, wn=wn, zeta=zeta: (lin.inertia() * wn * wn,
                                           2 * zeta * wn * lin.inertia()))
    for a, c, z in ((0.3, 1.0, 1.0), (1.0, 1.0, 1.0), (1.0, 0.5, 1.5), (2.0, 1.0, 1.0)):
        arm = np.array([a] * 7 + [0.0])
        ls, _ = smooth(with_armature(m0, arm))
        row(f'armature {a} kg m^2 on the pitch drives, gains x{c}, kd x{c * z:g}', ls,
            lambda _, c=c, z=z: (kp0 * c, kd0 * c * z))
    if not args.no_sim:
        lines += ['', '## Do the linear fixes walk? (the reference loop, 10 s)', '',
                  '| change | no delay | 5 ms |', '|---|---|---|']
        for name, law in (('whole PD law delayed (rate_loop=servo)', 'servo'),
                          ('shipped: rate loop at the drive', 'drive')):
            cells = []
            for delay in (0.0, 0.005):
                s = control_loop.summarize(control_loop.run(syn, 10.0, sensor_delay=delay,
                                                            rate_loop=law), settle=0.5)
                cells.append(f'falls at {s["walked_s"]:.2f} s' if s['fallen'] else
                             f'walks, CoP median {100 * s["cop_err_median_m"]:.1f} cm')
            lines.append(f'| {name} | ' + ' | '.join(cells) + ' |')
            print(lines[-1], flush=True)
        cells = []
        for delay in (0.0, 0.005):
            t_fall, first = simulate_oracle(syn, 6.0, 1.2, delay, 10.0)
            past10 = '' if first is None else f' ({first[0]} past 10° at {first[1]:.3f} s)'
            cells.append(('walks' if t_fall is None else f'falls at {t_fall:.2f} s') + past10)
        lines.append('| oracle Mc gains, 6 Hz, zeta 1.2 | ' + ' | '.join(cells) + ' |')
        print(lines[-1], flush=True)
        for a, c, z in ((1.0, 0.5, 1.5), (2.0, 1.0, 1.0)):
            cells = []
            for delay in (0.0, 0.005):
                out = simulate_armature(syn, np.array([a] * 7 + [0.0]), c, z, delay, 10.0)
                s = control_loop.summarize(out, settle=0.5)
                cells.append(f'falls at {s["walked_s"]:.1f} s' if s['fallen'] else
                             f'walks, CoP median {100 * s["cop_err_median_m"]:.1f} cm')
            lines.append(f'| armature {a}, gains x{c}, kd x{c * z:g} | ' + ' | '.join(cells)
                         + ' |')
            print(lines[-1], flush=True)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text('\n'.join(lines) + '\n')
    print(f'wrote {args.out}')


if __name__ == '__main__':
    main()
