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

"""The dynamic algorithm: the computed synergy of the upper body (eqs. 1-18, Fig. 7).

Given the prescribed leg synergy and its ZMP law (biped_control.synthesis.gait), the compensating
coordinates psi (trunk pitch) and theta (frontal tilt) obey the equations of dynamic connections
(eq. 1; eqs. 12-13 in the paper's expanded form; synthesis.zmp from the MuJoCo model):
M_x = M_y = 0 about the prescribed ZMP, which gives psi'' and theta'' from the state

    Y = (theta, psi, theta', psi')                        (the order of eq. 14)

and the legs.  A gait repeats when the half step maps Y onto its mirror image (eq. 14):

    Y^0 = eta Y^T,   eta = diag(-1, 1, -1, 1),

(the frontal angle changes sign because the next half step is the mirror image of this one).
The residual of eq. 15, r = (Y1^0 + Y1^T, Y2^0 - Y2^T, Y3^0 + Y3^T, Y4^0 - Y4^T), J = |r|.
It is driven to zero by the paper's scheme: the gradient method (eq. 5, with grad J of eq. 16)
far from the solution and, once J < J*, the local Newton method (eqs. 8, 9 with phi = A^-1 q of
eqs. 17-18).  The sensitivities dY^T/dY^0 come from finite differences of the half-step map.

Misprints in the printed eqs. 1-18 (Math. Biosci. 15, 1972)
    * eq. 14: the state vector is printed {theta, psi, theta, psi}; the last two entries are the
      rates theta', psi'.  Eq. 1 orders Y as (psi, theta, psi', theta'); eqs. 14-18 use
      (theta, psi, theta', psi'), which we follow.
    * after eq. 9 "combine criteria 6 and 10" must read "methods 5 and 9" (gradient, then the
      local method).
    * eq. 11 is the general form; with the half-step symmetry it is eq. 14's eta.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
import time

import numpy as np
from scipy.integrate import solve_ivp

from .gait import KinematicProgram
from ..plant.model import BipedModel, COORDS
from ..params import fingerprint
from ..synergy_file import CONTACT_CODES, CONTACT_NAMES, FORMAT_VERSION, Synergy  # noqa: F401
from .zmp import EXTERNAL_ANGLES, ZmpDynamics

ETA = np.diag([-1.0, 1.0, -1.0, 1.0])
_I_PSI = COORDS.index('trunk_pitch')
_I_THETA = COORDS.index('frontal')


class SynthesisError(RuntimeError):
    """No plausible periodic solution exists (or was found) for the requested gait."""


@dataclass
class SolverOptions:
    """Parameters of the repeatability solver (eqs. 5, 8, 9)."""

    j_star: float = 0.2          #: switch from the gradient method to the local one below J*
    #: try the damped local method (eq. 9) first, from the start point, and fall back to the
    #: gradient method (eq. 5) then the local one only if it stalls: the text after eq. 9
    #: allows the local method far from the solution while J decreases strictly monotonically
    local_first: bool = True
    j_tol: float = 1e-10         #: stop when J < j_tol
    max_gradient: int = 30       #: iterations of eq. 5 at most, then eq. 9 regardless
    max_newton: int = 40         #: iterations of eq. 9
    fd_step: float = 1e-5        #: finite-difference step for dY^T/dY^0
    fd_rtol: float = 1e-7        #: integrator tolerance of the difference runs
    #: the local method's steps are integrated at ``fd_rtol`` while J is at least this (an
    #: error of about fd_rtol |Y| is far below J there); below it, and for the J it returns,
    #: at ``rtol``
    loose_above: float = 1e-3
    rtol: float = 1e-10
    atol: float = 1e-12
    y_limit: float = 1.2         #: |theta|, |psi| beyond this (rad) abort a half step as diverged


@dataclass
class SolveReport:
    """What the repeatability solver did."""

    J: float
    gradient_iterations: int
    newton_iterations: int
    integrations: int
    wall_time: float
    history: list = field(default_factory=list)

    def as_dict(self) -> dict:
        """Return a JSON-friendly summary."""
        return {'J': self.J, 'gradient_iterations': self.gradient_iterations,
                'newton_iterations': self.newton_iterations,
                'integrations': self.integrations, 'wall_time_s': self.wall_time,
                'history': self.history}


class HalfStep:
    """The half-step map Y^0 -> Y^T of eq. 2 for one kinematic program (left anchor)."""

    def __init__(self, bm: BipedModel, prog: KinematicProgram, opts: SolverOptions | None = None):
        """Bind the model and the program; the anchor is the left foot at its half-step place."""
        self.bm, self.prog = bm, prog
        self.opts = opts or SolverOptions()
        self.zd = ZmpDynamics(bm)
        self.anchor_pos = prog.anchor_position(0)
        self.count = 0
        h = prog.half
        # integrate piece by piece between the switches of the contact phase and the ZMP law
        self.breaks = sorted({0.0, h, *prog.phase_breaks()})
        self.phases = [prog.phase(0.5 * (a + b)) for a, b in zip(self.breaks[:-1],
                                                                 self.breaks[1:])]
        self.pivot = 'flat'
        self._c = np.zeros(8)
        self._dc = np.zeros(8)

    def accelerations(self, t: float, y: np.ndarray, pivot: str | None = None) -> np.ndarray:
        """Return (theta'', psi'') from the equations of dynamic connections at (t, Y).

        ``pivot``: the anchor foot's contact phase ('heel', 'flat', 'toe'; default: the
        program's phase at t).
        """
        prog = self.prog
        pv = prog.phase(t) if pivot is None else pivot
        c, dc = self._c, self._dc
        q, dq, ddq = prog.legs_all(t)
        c[:6] = q
        dc[:6] = dq
        c[_I_THETA], c[_I_PSI], dc[_I_THETA], dc[_I_PSI] = y
        px, py, pz = prog.zmp_law.point(t)
        a = self.anchor_pos
        p = (a[0] + px, a[1] + py, a[2] + pz)
        dd_psi, dd_theta = self.zd.solve_accelerations(c, dc, ddq, p, 'l', self.anchor_pos, pv)
        return np.array([dd_theta, dd_psi])

    def rhs(self, t: float, y: np.ndarray) -> np.ndarray:
        """Return Y' for the ODE integrator (in the contact phase of the current piece)."""
        a = self.accelerations(t, y, self.pivot)
        return np.array([y[2], y[3], a[0], a[1]])

    def integrate(self, y0: np.ndarray, dense: bool = False, rtol: float | None = None):
        """Integrate over the half step; return Y^T (and the solutions per piece if dense)."""
        self.count += 1
        rtol = self.opts.rtol if rtol is None else rtol
        atol = self.opts.atol * rtol / self.opts.rtol
        y = np.asarray(y0, dtype=float)
        sols = []
        lim = self.opts.y_limit

        def diverged(t, yy):
            return lim - max(abs(yy[0]), abs(yy[1]))
        diverged.terminal = True

        for a, b, ph in zip(self.breaks[:-1], self.breaks[1:], self.phases):
            self.pivot = ph
            sol = solve_ivp(self.rhs, (a, b), y, method='DOP853', rtol=rtol, atol=atol,
                            dense_output=dense, events=diverged)
            if sol.status == 1:
                raise SynthesisError(
                    f'the upper body diverges during the half step (|theta| or |psi| reached '
                    f'{math.degrees(lim):.0f} deg at t = {sol.t[-1]:.3f} s)')
            if not sol.success:
                raise SynthesisError(f'integration of eq. 1 failed: {sol.message}')
            y = sol.y[:, -1]
            sols.append(sol)
        return (y, sols) if dense else y

    def residual(self, y0: np.ndarray) -> np.ndarray:
        """Return r of eq. 15: Y^0 - eta Y^T."""
        return np.asarray(y0) - ETA @ self.integrate(y0)

    def sensitivity(self, y0: np.ndarray, yT: np.ndarray | None = None) -> tuple:
        """Return (dY^T/dY^0 by forward differences, Y^T).

        The five runs of the difference quotient (base and four perturbed states) use the
        looser tolerance ``fd_rtol``: the matrix only steers the iteration (eqs. 5, 8), its
        error of about 1e-3 does not limit the accuracy of the solution, which is set by the
        residual evaluated at ``rtol``.
        """
        if yT is None:
            yT = self.integrate(y0)
        h, tol = self.opts.fd_step, self.opts.fd_rtol
        base = self.integrate(y0, rtol=tol)
        D = np.zeros((4, 4))
        for j in range(4):
            e = np.zeros(4)
            e[j] = h
            D[:, j] = (self.integrate(y0 + e, rtol=tol) - base) / h
        return D, yT


def solve_repeatability(hs: HalfStep, y0: np.ndarray | None = None) -> tuple:
    """Solve eq. 4 (J = 0) by the gradient method (eq. 5) then the local method (eqs. 8-9).

    The sensitivity matrix dY^T/dY^0 of eq. 7 is computed by forward differences (four
    half-step integrations) at each gradient iterate; the local method starts from the last one
    and keeps it current by Broyden's secant update along its own steps (a fresh difference
    matrix is computed only when a step fails to reduce J), so that each local iteration costs
    one integration.  Eq. 5's step length is adapted: the step that would zero J if J were
    linear along -grad J, halved until J decreases.  The gradient method's steps, and the local
    method's while J >= ``opts.loose_above``, are integrated at the looser ``fd_rtol`` (their
    error is far below J); the local method's last steps and the J returned at ``rtol``.

    With ``opts.local_first`` the local method runs first, from ``y0``; only if it stalls
    does the solver start again from ``y0`` in the paper's order, gradient method first (the
    report counts every integration of both, and its history says which order solved it).

    Returns (Y^0, SolveReport).  Raises SynthesisError when no solution is reached.
    """
    o = hs.opts
    t0 = time.perf_counter()
    count0 = hs.count
    hist = []
    if o.local_first:
        try:
            y, ng, nn, J = _solve(hs, y0, 0, hist)
        except SynthesisError as exc:
            hist.append((f'local first stalled ({exc}): gradient first', None))
            y, ng, nn, J = _solve(hs, y0, o.max_gradient, hist)
    else:
        y, ng, nn, J = _solve(hs, y0, o.max_gradient, hist)
    rep = SolveReport(J=J, gradient_iterations=ng, newton_iterations=nn,
                      integrations=hs.count - count0, wall_time=time.perf_counter() - t0,
                      history=hist)
    return y, rep


def _solve(hs: HalfStep, y0, max_gradient: int, hist: list) -> tuple:
    """Run eq. 5 (at most ``max_gradient`` iterations) then eqs. 8-9; return (Y0, ng, nn, J)."""
    o = hs.opts
    y = np.zeros(4) if y0 is None else np.asarray(y0, dtype=float).copy()
    flip = np.array([1.0, -1.0, 1.0, -1.0])

    def evaluate(yy, rtol=None):
        try:
            yT = hs.integrate(yy, rtol=rtol)
        except SynthesisError:
            return None, None, math.inf
        r = yy - ETA @ yT
        return r, yT, float(np.linalg.norm(r))

    r, yT, J = evaluate(y)
    if r is None:
        try:
            hs.integrate(y)
        except SynthesisError as exc:
            raise SynthesisError(f'no half step from the initial state: {exc}') from None
    hist.append(('start', J))
    ng = nn = 0
    D = None
    eps = 1.0
    # eq. 5: the gradient method with grad J of eq. 16 (= D_r^T r / J, D_r = dr/dY^0)
    while J >= o.j_star and ng < max_gradient:
        D, _ = hs.sensitivity(y, yT)
        Dr = np.eye(4) - ETA @ D
        grad = Dr.T @ r / J
        ng += 1
        while True:
            step = -eps * J * grad / max(float(np.dot(grad, grad)), 1e-300)
            rc, yTc, Jc = evaluate(y + step, o.fd_rtol)   # far from J = 0: looser tolerance
            if Jc < J:
                D = D + np.outer(yTc - yT - D @ step, step) / float(np.dot(step, step))
                y, r, yT, J = y + step, rc, yTc, Jc
                eps = min(1.0, 2.0 * eps)
                break
            eps *= 0.5
            if eps < 1e-8:
                raise SynthesisError(f'the gradient method stalls at J = {J:.3g}')
        hist.append(('gradient', J))
    # Past max_gradient the damped local method takes over anyway: eq. 9 with eps chosen so
    # that J decreases monotonically (the paper: "if J is changing strictly monotonously, the
    # method can be used also when the phase coordinate differs considerably").
    # eqs. 8, 9, 17, 18: the local method, phi = A^-1 q
    if ng:                          # the local method: J evaluated anew at the full tolerance
        r, yT, J = evaluate(y)
    fresh = False
    if D is None and J >= o.j_tol:  # (a start already within j_tol needs no matrix)
        D, _ = hs.sensitivity(y, yT)
        fresh = True
    loose = False                   # whether the current J comes from a looser integration
    while (J >= o.j_tol or loose) and nn < o.max_newton:
        if J < o.j_tol:             # converged on a loose J: check it at the full tolerance
            r, yT, J = evaluate(y)
            loose = False
            hist.append(('check', J))
            continue
        Amat = D + np.diag(flip)      # eq. 18: A = dY^T/dY^0 + diag(1, -1, 1, -1)
        q = np.array([-yT[0] - y[0], y[1] - yT[1], -yT[2] - y[2], y[3] - yT[3]])   # eq. 17
        try:
            phi = np.linalg.solve(Amat, q)
        except np.linalg.LinAlgError:
            raise SynthesisError('the sensitivity matrix A of eq. 18 is singular') from None
        nn += 1
        lam = 1.0                   # eq. 9: eps chosen small enough for J to decrease
        tol = o.fd_rtol if J >= o.loose_above else None
        while lam >= 1.0 / 16:
            step = lam * phi
            rc, yTc, Jc = evaluate(y + step, tol)
            if Jc < J:
                break
            lam *= 0.5
        if Jc < J:
            D = D + np.outer(yTc - yT - D @ step, step) / float(np.dot(step, step))
            y, r, yT, J = y + step, rc, yTc, Jc
            fresh = False
            loose = tol is not None
        elif not fresh:             # the secant matrix has gone stale: difference it anew
            D, _ = hs.sensitivity(y, yT)
            fresh = True
        elif J < 1e-10:             # at the accuracy floor of the integration: converged
            hist.append(('newton-floor', J))
            break
        else:
            raise SynthesisError(f'the local method stalls at J = {J:.3g}')
        hist.append(('newton', J))
    if J >= o.j_tol and J > 1e-8:
        raise SynthesisError(f'the local method did not converge (J = {J:.3g})')
    return y, ng, nn, J


# ---------------------------------------------------------------------------------------------
# The complete synergy of one full step (period T): what the nodes load.

PLAUSIBLE = {
    'upper_body_angle': math.radians(25.0),   #: |psi|, |theta| bound (rad)
    'upper_body_rate': 2.0,                    #: |psi'|, |theta'| bound (rad/s), human trunk
    'swing_clearance': 0.005,                  #: m, lowest pad of the swing foot above ground
}


def playback_zmp_error(syn: Synergy, prog, bm: BipedModel, rate: float = 1000.0) -> dict:
    """Return how far the ZMP of the program as played back lies from the law (metres).

    The function generators play ``Synergy.evaluate`` through the gait schedule
    (blocks.schedule.GaitSchedule, the nodes' own path); here it is evaluated on a grid
    of ``rate`` Hz, offset by half a grid step from the stored samples, over one period, and
    the ZMP of the model in that motion (the anchor in its contact phase) is compared with the
    prescribed law of ``prog``.  Returns the median, 99th percentile and maximum distance.
    """
    from ..blocks.schedule import GaitSchedule
    T = syn.period
    t = (np.arange(int(round(T * rate))) + 0.5) / rate
    q, dq, ddq = GaitSchedule(syn).evaluate(t)
    law = prog.zmp(t)
    zd = ZmpDynamics(bm)
    err = np.empty(len(t))
    half = T / 2
    for i, ti in enumerate(t):
        k = int(ti // half)
        tau = ti - k * half
        zd.place(q[i], dq[i], ddq[i], 'lr'[k % 2], prog.anchor_position(k), prog.phase(tau))
        err[i] = float(np.hypot(*(zd.zmp_point(law[i, 2])[:2] - law[i, :2])))
    return {'rate_hz': rate, 'p50': float(np.median(err)), 'p99': float(np.percentile(err, 99)),
            'max': float(err.max())}


def plausibility(syn: Synergy, bm: BipedModel) -> list:
    """Return the list of violated plausibility conditions (empty when plausible)."""
    bad = []
    lim = PLAUSIBLE['upper_body_angle']
    for k, name in ((_I_PSI, 'psi'), (_I_THETA, 'theta')):
        amax = float(np.max(np.abs(syn.phi[:, k])))
        if amax > lim:
            bad.append(f'|{name}| reaches {math.degrees(amax):.1f} deg > '
                       f'{math.degrees(lim):.0f} deg')
        rmax = float(np.max(np.abs(syn.dphi[:, k])))
        if rmax > PLAUSIBLE['upper_body_rate']:
            bad.append(f'|{name}\'| reaches {rmax:.2f} rad/s > '
                       f'{PLAUSIBLE["upper_body_rate"]} rad/s')
    for k, name in enumerate(COORDS[:6]):
        lo, hi = bm.range_of(name)
        if syn.phi[:, k].min() < lo or syn.phi[:, k].max() > hi:
            bad.append(f'{name} leaves its range [{math.degrees(lo):.0f}, '
                       f'{math.degrees(hi):.0f}] deg')
    return bad


def synthesize(bm: BipedModel, prog: KinematicProgram, opts: SolverOptions | None = None,
               samples_per_half: int = 500, playback: bool = True,
               y0: np.ndarray | None = None) -> tuple:
    """Compute the complete synergy for one kinematic program (eqs. 1-18, 25-28).

    Returns (Synergy, SolveReport).  Raises SynthesisError with the reason when no plausible
    periodic solution exists for this (S, T).
    """
    hs = HalfStep(bm, prog, opts)
    y0s, rep = solve_repeatability(hs, y0)
    _, sols = hs.integrate(y0s, dense=True)
    half, T = prog.half, prog.T
    n_h = samples_per_half
    th = np.arange(n_h) * half / n_h
    Yh = np.empty((n_h, 4))
    for sol in sols:
        sel = (th >= sol.t[0] - 1e-12) & (th <= sol.t[-1] + 1e-12)
        Yh[sel] = sol.sol(th[sel]).T
    acc = np.array([hs.accelerations(t, y) for t, y in zip(th, Yh)])
    acc_end = hs.accelerations(half, sols[-1].y[:, -1], hs.phases[-1])    # left limit at T/2
    # full period: the second half is the mirror image (eq. 14)
    t = np.arange(2 * n_h) * T / (2 * n_h)
    n = len(t)
    phi, dphi, ddphi = np.zeros((n, 8)), np.zeros((n, 8)), np.zeros((n, 8))
    q, dq, ddq = prog.legs_all(t)
    phi[:, :6], dphi[:, :6], ddphi[:, :6] = q, dq, ddq
    for half_k, sgn in ((0, 1.0), (1, -1.0)):
        sl = slice(half_k * n_h, (half_k + 1) * n_h)
        phi[sl, _I_THETA], phi[sl, _I_PSI] = sgn * Yh[:, 0], Yh[:, 1]
        dphi[sl, _I_THETA], dphi[sl, _I_PSI] = sgn * Yh[:, 2], Yh[:, 3]
        ddphi[sl, _I_THETA], ddphi[sl, _I_PSI] = sgn * acc[:, 0], acc[:, 1]
    zd = hs.zd
    anchor = (t >= half - 1e-12).astype(int)
    anchor_pos = np.array([prog.anchor_position(int(k)) for k in anchor])
    zmp = prog.zmp(t)
    zmp_model = np.zeros((n, 3))
    alpha = np.ones(n)
    loads = np.zeros((n, 8))
    A = np.zeros((n, 8, 10))
    contact = np.zeros((n, 2), dtype=int)
    for i in range(n):
        side = 'lr'[anchor[i]]
        tau = t[i] - anchor[i] * half
        pv, other = prog.phase(tau), prog.other_phase(tau)
        contact[i] = CONTACT_CODES[pv], CONTACT_CODES[other]
        zd.place(phi[i], dphi[i], ddphi[i], side, anchor_pos[i], pv)
        zmp_model[i] = zd.zmp_point(zmp[i, 2])
        alpha[i] = prog.zmp_law.anchor_share(tau)
        loads[i] = zd.joint_loads(phi[i], dphi[i], ddphi[i], side, anchor_pos[i], alpha[i], pv,
                                  'flat' if other == 'swing' else other)
        A[i], _ = zd.sensitivity(phi[i], dphi[i], side, anchor_pos[i], pv)
    B = np.stack([zd.external_matrix('l'), zd.external_matrix('r')])
    Bn = B[anchor][:, :, :8]              # xi_s = xi_f = 0 on the nominal synergy
    beta, dbeta, ddbeta = (np.einsum('nij,nj->ni', Bn, x) for x in (phi, dphi, ddphi))
    err = np.linalg.norm(zmp_model[:, :2] - zmp[:, :2], axis=1)
    meta = {
        'format_version': FORMAT_VERSION, 'gait': prog.spec.kind, 'S': prog.S, 'T': prog.T,
        'step_length': prog.step, 'rise': prog.rise, 'speed': prog.speed,
        'double_support_s': prog.t_ds, 'zmp_blend': prog.spec.zmp.blend,
        'coords': list(COORDS), 'Y0': y0s.tolist(), 'Y_order': ['theta', 'psi', 'dtheta', 'dpsi'],
        'solver': rep.as_dict(), 'zmp_error_max_m': float(err.max()),
        'params_source': bm.params.source, 'samples': 2 * samples_per_half,
        'biped': {'fingerprint': fingerprint(bm.params), 'mass': bm.params.body_mass,
                  'height': bm.params.height, 'source': bm.params.source},
        'program_fit_error_rad': prog.fit_error, 'refine_rms_m': prog.refine_history,
        'hip_height': prog.hip_height, 'com_height': prog.com_height,
        'pelvis_bob': prog.pelvis_bob,
    }
    meta['external_angles'] = list(EXTERNAL_ANGLES)
    q_end, dq_end, ddq_end = prog.legs_all(np.array([half, T]))
    ddphi_end = np.zeros((2, 8))
    ddphi_end[:, :6] = ddq_end
    ddphi_end[0, _I_THETA], ddphi_end[0, _I_PSI] = acc_end[0], acc_end[1]
    ddphi_end[1, _I_THETA], ddphi_end[1, _I_PSI] = -acc_end[0], acc_end[1]
    meta['contact_codes'] = CONTACT_CODES
    meta['phase_breaks_s'] = list(prog.phase_breaks())
    syn = Synergy(meta, t, phi, dphi, ddphi, beta, dbeta, ddbeta, zmp, zmp_model, anchor,
                  anchor_pos, alpha, loads, A, B, contact, ddphi_end)
    if playback:
        meta['playback_zmp_error_m'] = playback_zmp_error(syn, prog, bm)
    from .biometric import compare_with_winter
    meta['winter'] = compare_with_winter(prog)
    meta['kinematic_algorithm'] = 'biometric' if prog.spec.biometric is not None else \
        'footprint paths'
    if prog.spec.biometric is not None:
        meta['biometric'] = {'closure_error_m': prog.closure_error,
                             'exchange_correction_deg': prog.closure_fix_deg,
                             'midswing_clearance_m': prog.swing_clearance,
                             'correction_max_deg': prog.correction_max_deg,
                             'zmp_centre_m': prog.zmp_law.centre,
                             't_ab_s': prog.zmp_law.t_ab, 't_bc_s': prog.zmp_law.t_bc,
                             'natural_zmp_mean_m': prog.zmp_law.natural_mean}
    bad = plausibility(syn, bm)
    meta['plausible'] = not bad
    meta['implausible_because'] = bad
    return syn, rep
