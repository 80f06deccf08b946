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

Given the prescribed leg synergy and its ZMP law (biped_control.gait), the compensating
coordinates psi (trunk pitch) and theta (frontal tilt) obey the equations of dynamic connections
(eq. 1; eqs. 12-13 in the paper's expanded form; biped_control.zmp from the MuJoCo model):
M_x = M_y = 0 about the prescribed ZMP, which gives psi'' and theta'' from the state

    Y = (theta, psi, theta', psi')                        (the order of eq. 14)

and the legs.  A gait repeats when the half step maps Y onto its mirror image (eq. 14):

    Y^0 = eta Y^T,   eta = diag(-1, 1, -1, 1),

(the frontal angle changes sign because the next half step is the mirror image of this one).
The residual of eq. 15, r = (Y1^0 + Y1^T, Y2^0 - Y2^T, Y3^0 + Y3^T, Y4^0 - Y4^T), J = |r|.
It is driven to zero by the paper's scheme: the gradient method (eq. 5, with grad J of eq. 16)
far from the solution and, once J < J*, the local Newton method (eqs. 8, 9 with phi = A^-1 q of
eqs. 17-18).  The sensitivities dY^T/dY^0 come from finite differences of the half-step map.

Misprints in the printed eqs. 1-18 (as in /work/shared/seed)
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
from .model import BipedModel, COORDS
from .zmp import ZmpDynamics

ETA = np.diag([-1.0, 1.0, -1.0, 1.0])
FORMAT_VERSION = 1
_I_PSI = COORDS.index('trunk_pitch')
_I_THETA = COORDS.index('frontal')


class SynthesisError(RuntimeError):
    """No plausible periodic solution exists (or was found) for the requested gait."""


@dataclass
class SolverOptions:
    """Parameters of the repeatability solver (eqs. 5, 8, 9)."""

    j_star: float = 5e-2         #: switch from the gradient method to the local one below J*
    j_tol: float = 1e-10         #: stop when J < j_tol
    max_gradient: int = 60       #: iterations of eq. 5
    max_newton: int = 30         #: iterations of eq. 9
    eps_gradient: float = 0.05   #: initial step of eq. 5 (halved on failure, grown on success)
    fd_step: float = 1e-6        #: finite-difference step for dY^T/dY^0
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
        law = prog.spec.zmp
        h = prog.half
        brk = [prog.t_ds] if prog.t_ds > 0 else []
        if law.blend == 0.0:     # the stepwise law of Fig. 5: integrate piece by piece
            brk += [law.t_ab * h, law.t_bc * h]
        self.breaks = sorted({0.0, h, *[b for b in brk if 0 < b < h]})
        self._c = np.zeros(8)
        self._dc = np.zeros(8)

    def accelerations(self, t: float, y: np.ndarray) -> np.ndarray:
        """Return (theta'', psi'') from the equations of dynamic connections at (t, Y)."""
        prog = self.prog
        c, dc = self._c, self._dc
        q, dq, ddq = prog.legs_all(t)
        c[:6] = q
        dc[:6] = dq
        c[_I_THETA], c[_I_PSI], dc[_I_THETA], dc[_I_PSI] = y
        px, py, pz = prog.zmp_law.point(t)
        a = self.anchor_pos
        p = (a[0] + px, a[1] + py, a[2] + pz)
        dd_psi, dd_theta = self.zd.solve_accelerations(c, dc, ddq, p, 'l', self.anchor_pos)
        return np.array([dd_theta, dd_psi])

    def rhs(self, t: float, y: np.ndarray) -> np.ndarray:
        """Return Y' for the ODE integrator."""
        a = self.accelerations(t, y)
        return np.array([y[2], y[3], a[0], a[1]])

    def integrate(self, y0: np.ndarray, dense: bool = False):
        """Integrate over the half step; return Y^T (and the solutions per piece if dense)."""
        self.count += 1
        y = np.asarray(y0, dtype=float)
        sols = []
        lim = self.opts.y_limit

        def diverged(t, yy):
            return lim - max(abs(yy[0]), abs(yy[1]))
        diverged.terminal = True

        for a, b in zip(self.breaks[:-1], self.breaks[1:]):
            sol = solve_ivp(self.rhs, (a, b), y, method='DOP853', rtol=self.opts.rtol,
                            atol=self.opts.atol, dense_output=dense, events=diverged)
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
        """Return (dY^T/dY^0 by forward differences, Y^T)."""
        if yT is None:
            yT = self.integrate(y0)
        h = self.opts.fd_step
        D = np.zeros((4, 4))
        for j in range(4):
            e = np.zeros(4)
            e[j] = h
            D[:, j] = (self.integrate(y0 + e) - yT) / h
        return D, yT


def solve_repeatability(hs: HalfStep, y0: np.ndarray | None = None) -> tuple:
    """Solve eq. 4 (J = 0) by the gradient method (eq. 5) then the local method (eqs. 8-9).

    Returns (Y^0, SolveReport).  Raises SynthesisError when no solution is reached.
    """
    o = hs.opts
    t0 = time.perf_counter()
    count0 = hs.count
    y = np.zeros(4) if y0 is None else np.asarray(y0, dtype=float).copy()
    hist = []

    def evaluate(yy):
        yT = hs.integrate(yy)
        r = yy - ETA @ yT
        return r, yT, float(np.linalg.norm(r))

    try:
        r, yT, J = evaluate(y)
    except SynthesisError as exc:
        raise SynthesisError(f'no half step from the initial state: {exc}') from None
    hist.append(('start', J))
    eps = o.eps_gradient
    ng = nn = 0
    # eq. 5: the gradient method with grad J of eq. 16 (= D_r^T r / J, D_r = dr/dY^0)
    while J >= o.j_star and ng < o.max_gradient:
        D, _ = hs.sensitivity(y, yT)
        Dr = np.eye(4) - ETA @ D
        grad = Dr.T @ r / J
        ng += 1
        while True:
            cand = y - eps * J * grad / max(np.dot(grad, grad), 1e-300)
            try:
                rc, yTc, Jc = evaluate(cand)
            except SynthesisError:
                Jc = math.inf
            if Jc < J:
                y, r, yT, J = cand, rc, yTc, Jc
                eps = min(1.0, eps * 1.5)
                break
            eps *= 0.5
            if eps < 1e-8:
                raise SynthesisError(f'the gradient method stalls at J = {J:.3g}')
        hist.append(('gradient', J))
    if J >= o.j_star:
        raise SynthesisError(f'the gradient method did not reach J* = {o.j_star} in '
                             f'{o.max_gradient} iterations (J = {J:.3g})')
    # eqs. 8, 9, 17, 18: the local method, phi = A^-1 q with A = dr/dY^0 up to row signs
    while J >= o.j_tol and nn < o.max_newton:
        D, _ = hs.sensitivity(y, yT)
        Amat = D.copy()             # eq. 18: A_ij = dY_i^T/dY_j^0 + eta_ii delta_ij ...
        Amat[np.diag_indices(4)] += np.array([1.0, -1.0, 1.0, -1.0])
        q = np.array([-yT[0] - y[0], y[1] - yT[1], -yT[2] - y[2], y[3] - yT[3]])   # eq. 17
        try:
            phi = np.linalg.solve(Amat, q)
        except np.linalg.LinAlgError:
            raise SynthesisError('the sensitivity matrix A of eq. 18 is singular') from None
        nn += 1
        lam = 1.0                   # eq. 9: eps chosen small enough for J to decrease
        while True:
            cand = y + lam * phi
            try:
                rc, yTc, Jc = evaluate(cand)
            except SynthesisError:
                Jc = math.inf
            if Jc < J:
                y, r, yT, J = cand, rc, yTc, Jc
                break
            lam *= 0.5
            if lam < 1e-6:
                raise SynthesisError(f'the local method stalls at J = {J:.3g}')
        hist.append(('newton', J))
    if J >= o.j_tol and J > 1e-8:
        raise SynthesisError(f'the local method did not converge (J = {J:.3g})')
    rep = SolveReport(J=J, gradient_iterations=ng, newton_iterations=nn,
                      integrations=hs.count - count0, wall_time=time.perf_counter() - t0,
                      history=hist)
    return y, rep
