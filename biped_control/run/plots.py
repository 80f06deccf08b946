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

"""Plots of the synthesized synergy: Fig. 7's phase plane, the ZMP path, the (S, T) map."""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib
matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ..plant.model import BipedModel, COORDS  # noqa: E402

_PSI, _THETA = COORDS.index('trunk_pitch'), COORDS.index('frontal')


def phase_plane(syn, path: Path, title: str = '') -> None:
    """Plot the closed psi-theta curve of Fig. 7 (degrees) and the two phase portraits."""
    psi, th = np.degrees(syn.phi[:, _PSI]), np.degrees(syn.phi[:, _THETA])
    dpsi, dth = np.degrees(syn.dphi[:, _PSI]), np.degrees(syn.dphi[:, _THETA])
    fig, ax = plt.subplots(1, 3, figsize=(13, 4.2))
    for a, x, y, xl, yl in ((ax[0], th, psi, 'theta [deg]', 'psi [deg]'),
                            (ax[1], th, dth, 'theta [deg]', "theta' [deg/s]"),
                            (ax[2], psi, dpsi, 'psi [deg]', "psi' [deg/s]")):
        a.plot(np.append(x, x[0]), np.append(y, y[0]), 'k-', lw=1.2)
        a.plot(x[0], y[0], 'ro', ms=4, label='t = 0 (left heel strike)')
        a.set_xlabel(xl)
        a.set_ylabel(yl)
        a.grid(alpha=0.3)
    ax[0].legend(fontsize=8)
    m = syn.meta
    fig.suptitle(title or f"{m['gait']} gait, S = {m['S']:.2f}, T = {m['T']:.2f} s: "
                 f"compensating coordinates (cf. Fig. 7), J = {m['solver']['J']:.1e}; "
                 f"amplitudes psi {amplitude(syn.phi[:, _PSI]):.1f} deg, theta "
                 f"{amplitude(syn.phi[:, _THETA]):.1f} deg")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _foot_outline(bm: BipedModel, n: np.ndarray, side_sign: float):
    fg = bm.foot
    x0, x1 = fg.heel_x - fg.nominal[0], fg.toe_x - fg.nominal[0]
    w = bm.params.foot_width / 2
    return np.array([[x0, -w], [x1, -w], [x1, w], [x0, w], [x0, -w]]) + n[:2]


def zmp_path(syn, bm: BipedModel, path: Path) -> None:
    """Plot the prescribed and the model's ZMP over two steps with the feet and triangles ABC."""
    fig, ax = plt.subplots(figsize=(11, 3.8))
    td = bm.params.transducers
    tri = np.vstack([td.points(), td.points()[:1]])
    steps = 4
    step = syn.meta['step_length']
    for k in range(-1, steps + 1):
        y = bm.params.hip_width / 2 * (1 if k % 2 == 0 else -1)
        n = np.array([k * step, y])
        o = _foot_outline(bm, n, 1.0)
        ax.plot(o[:, 0], o[:, 1], color='0.6', lw=1)
        ax.plot(tri[:, 0] + n[0], tri[:, 1] + n[1], color='tab:blue', lw=0.8, alpha=0.7)
    T = syn.period
    for rep in range(steps // 2):
        shift = np.array([2 * rep * step, 0.0])
        lab = rep == 0
        ax.plot(syn.zmp[:, 0] + shift[0], syn.zmp[:, 1], 'r-', lw=2, alpha=0.6,
                label='prescribed ZMP law (Figs. 2, 5)' if lab else None)
        ax.plot(syn.zmp_model[:, 0] + shift[0], syn.zmp_model[:, 1], 'k--', lw=1,
                label='ZMP of the model along the synergy' if lab else None)
    ax.set_aspect('equal')
    ax.set_xlabel('x [m]')
    ax.set_ylabel('y [m]')
    ax.set_title(f"ZMP under the feet ({syn.meta['gait']}, S = {syn.meta['S']:.2f}, "
                 f"T = {T:.2f} s; blue: transducer triangles A-B-C of Fig. 9)")
    ax.legend(fontsize=8, loc='upper left')
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def joint_programs(syn, prog, path: Path) -> None:
    """Plot the left hip, knee, ankle against Winter's curves, psi, theta and the loads.

    The legends give r and the mean-removed RMS of the summary's comparison with Winter.
    """
    from ..synthesis.biometric import winter_curves
    t = syn.t / syn.period
    fig, ax = plt.subplots(2, 3, figsize=(13, 6.5))
    names = [('l_hip_pitch', 'hip'), ('l_knee', 'knee'), ('l_ankle_pitch', 'ankle')]
    ref = winter_curves()
    cmp = syn.meta.get('winter', {})
    for j, (nm, key) in enumerate(names):
        a = ax[0, j]
        q = np.degrees(syn.phi[:, COORDS.index(nm)])
        a.plot(t * 100, q, 'k-', label='program (left leg)')
        w = np.degrees(ref['raw'][key])
        if key == 'ankle':          # Winter's ankle is relative to heel strike: align the means
            w = w - w.mean() + q.mean()
        c = cmp.get(key)
        lab = 'Winter App. A (level walking)' + (
            f'\nr = {c["r"]:.3f}, RMS = {c["rms_deg"]:.1f} deg (mean removed)' if c else '')
        a.plot(ref['u'] * 100, w, 'o', color='tab:orange', ms=2.5, label=lab)
        a.set_title(nm + (' (mean aligned)' if key == 'ankle' else ''))
        a.set_xlabel('% of the period (left heel strike = 0)')
        a.set_ylabel('deg')
        a.grid(alpha=0.3)
        a.legend(fontsize=7)
    for j, (k, nm) in enumerate(((_PSI, 'psi (trunk pitch)'), (_THETA, 'theta (frontal)'))):
        a = ax[1, j]
        a.plot(t * 100, np.degrees(syn.phi[:, k]), 'k-')
        a.set_title(f'{nm}: amplitude {amplitude(syn.phi[:, k]):.2f} deg')
        a.set_xlabel('% of the period')
        a.set_ylabel('deg')
        a.grid(alpha=0.3)
    a = ax[1, 2]
    for k in range(6):
        a.plot(t * 100, syn.loads[:, k], lw=1, label=COORDS[k])
    a.set_title('nominal servo loads F_L (N m)')
    a.legend(fontsize=6, ncol=2)
    a.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def zmp_on_foot(syn, bm: BipedModel, path: Path) -> None:
    """Plot the ZMP along the anchor foot over the half step, with its contact phases (Fig. 5).

    x of the prescribed and of the model's ZMP relative to the anchor's footprint point N,
    with the heel pad A and the toe line B-C of the foot and the rear foot's toe line; the
    background marks the phases: double support, heel (a), whole foot (b), toes (c).
    """
    from ..synergy_file import CONTACT_CODES
    n = len(syn.t)
    h = n // 2
    tt = syn.t[:h] / syn.period * 100
    x = syn.zmp[:h, 0] - syn.anchor_pos[:h, 0]
    xm = syn.zmp_model[:h, 0] - syn.anchor_pos[:h, 0]
    td = bm.params.transducers
    fig, ax = plt.subplots(figsize=(10, 4.2))
    colours = {CONTACT_CODES['heel']: 'tab:orange', CONTACT_CODES['toe']: 'tab:green'}
    c = syn.contact[:h, 0]
    ds = syn.alpha[:h] < 1.0
    for sel, col, lab in ((ds, '0.85', 'double support'),
                          (c == CONTACT_CODES['heel'], colours[CONTACT_CODES['heel']], 'a: heel'),
                          (c == CONTACT_CODES['toe'], colours[CONTACT_CODES['toe']], 'c: toes')):
        if np.any(sel):
            ax.fill_between(tt, -0.6, 0.3, where=sel, color=col, alpha=0.25, label=lab,
                            step='mid')
    ax.axhline(-td.d1, color='tab:blue', lw=0.8, ls=':', label='heel pad A (l1 = d1)')
    ax.axhline(td.d2, color='tab:blue', lw=0.8, ls='--', label='toe pads B-C (l2 = d2)')
    ax.axhline(td.d2 - syn.meta['step_length'], color='tab:purple', lw=0.8, ls='--',
               label="rear foot's toe pads")
    ax.plot(tt, x, 'r-', lw=2, alpha=0.6, label='prescribed ZMP law')
    ax.plot(tt, xm, 'k--', lw=1, label="model's ZMP along the synergy")
    ax.set_ylim(min(-0.2, float(x.min()) - 0.05), 0.25)
    ax.set_xlabel('% of the period (the half step from a heel strike)')
    ax.set_ylabel('x relative to the anchor footprint N [m]')
    ax.set_title(f"ZMP on the rolling foot ({syn.meta['gait']}, S = {syn.meta['S']:.2f}, "
                 f"T = {syn.period:.2f} s)")
    ax.legend(fontsize=7, loc='lower right', ncol=2)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def st_map(results: list, path: Path, gait: str) -> None:
    """Plot the (S, T) map: where plausible periodic solutions exist and psi, theta amplitudes."""
    fig, ax = plt.subplots(1, 2, figsize=(12, 4.6))
    Ss = sorted({r['S'] for r in results})
    Ts = sorted({r['T'] for r in results})
    for a, key, lab in ((ax[0], 'psi_amp_deg', 'psi amplitude [deg]'),
                        (ax[1], 'theta_amp_deg', 'theta amplitude [deg]')):
        grid = np.full((len(Ts), len(Ss)), np.nan)
        for r in results:
            if r['plausible']:
                grid[Ts.index(r['T']), Ss.index(r['S'])] = r[key]
        im = a.imshow(grid, origin='lower', aspect='auto', cmap='viridis',
                      extent=_extent(Ss, Ts))
        fig.colorbar(im, ax=a, label=lab)
        for r in results:
            if not r['plausible']:
                a.plot(r['S'], r['T'], 'rx', ms=9, mew=2)
        a.set_xlabel('S (step-length parameter, eq. 46)')
        a.set_ylabel('T [s] (period)')
        a.set_title(f'{gait}: {lab}; x = no plausible periodic solution')
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _extent(xs, ys):
    def edges(v):
        if len(v) == 1:
            return v[0] - 0.5, v[0] + 0.5
        d0, d1 = (v[1] - v[0]) / 2, (v[-1] - v[-2]) / 2
        return v[0] - d0, v[-1] + d1
    x0, x1 = edges(xs)
    y0, y1 = edges(ys)
    return [x0, x1, y0, y1]


def amplitude(x: np.ndarray) -> float:
    """Return half the peak-to-peak excursion, in degrees."""
    return 0.5 * math.degrees(float(np.max(x) - np.min(x)))


def stability_region(model, path: Path, title: str = '', safety: float = 0.5,
                     n: int = 401) -> None:
    """Plot Figs. 13-14 for a Fig. 12 model (biped_control.synthesis.stability.EquivalentModel).

    Left: E_p(xi) - E_p(0) with the critical angles xi* and the barriers E_p* - E_p(0) of both
    sides (Fig. 14), and the kinetic energy margin E_k1 <= E_p* - E_p1 of eq. 73 at one angle
    (Fig. 13).  Right: the closed admissible region |xi'| <= sqrt(2 (E_p* - E_p)/J_0) of eq. 74
    in the (xi, xi') plane (shaded), the dashed line where the margin falls to ``safety`` (the
    "stability margin coefficient": compensation engaged beyond it) and, dotted, the exact
    boundary of the model with its landings on the other edge (``rule='impacts'``).
    """
    xp, xn = model.critical_angle(1), model.critical_angle(-1)
    span = 1.4 * max(abs(xp), abs(xn), 1e-3)
    xi = np.linspace(-span, span, n)
    ep = model.potential_energy(xi) - model.upright_energy
    fig, ax = plt.subplots(1, 2, figsize=(13, 4.8))
    a = ax[0]
    field = any(model.accel) or model.moment
    a.plot(np.degrees(xi), ep, 'k-', lw=1.5, label='E_p(xi) - E_p(0) (eqs. 68-69' + (
        ', with the frozen inertial field)' if field else ')'))
    for s, x, c in ((1, xp, 'tab:red'), (-1, xn, 'tab:blue')):
        b = model.barrier(s)
        a.axvline(np.degrees(x), color=c, ls=':', lw=1)
        a.axhline(b, color=c, ls=':', lw=1,
                  label=f"xi* = {np.degrees(x):+.2f} deg, E_p* - E_p(0) = {b:.3f} J "
                        f"({'xi > 0' if s > 0 else 'xi < 0'})")
    x1 = 0.5 * xp
    e1 = float(model.potential_energy(x1) - model.upright_energy)
    a.annotate('', xy=(np.degrees(x1), model.barrier(1)), xytext=(np.degrees(x1), e1),
               arrowprops=dict(arrowstyle='<->', color='tab:green'))
    a.text(np.degrees(x1), 0.5 * (e1 + model.barrier(1)), 'E_k1 <= E_p* - E_p1 (eq. 73)  ',
           color='tab:green', fontsize=8, va='center', ha='right')
    a.set_xlabel('xi [deg]')
    a.set_ylabel('J')
    a.set_title('Fig. 14: potential energy against the perturbation xi')
    a.legend(fontsize=7, loc='lower right')
    a.grid(alpha=0.3)
    a = ax[1]
    rate = model.critical_rate(xi)
    ok = np.isfinite(rate)
    a.fill_between(np.degrees(xi[ok]), -np.degrees(rate[ok]), np.degrees(rate[ok]),
                   color='tab:green', alpha=0.25, label='admissible (eqs. 72-74)')
    a.plot(np.degrees(xi[ok]), np.degrees(rate[ok]), 'g-', lw=1)
    a.plot(np.degrees(xi[ok]), -np.degrees(rate[ok]), 'g-', lw=1)
    vmax = 1.4 * float(np.nanmax(rate)) if np.any(ok) else 1.0
    X, V = np.meshgrid(xi, np.linspace(-vmax, vmax, 241))
    mu_p = model.margin(X, V, 'paper')
    a.contour(np.degrees(X), np.degrees(V), np.where(np.isfinite(mu_p), mu_p, -1.0), [safety],
              colors='k', linestyles='--', linewidths=1)
    a.plot([], [], 'k--', lw=1, label=f'margin coefficient {safety:g} (compensation beyond)')
    mu_i = model.margin(X, V, 'impacts')
    a.contourf(np.degrees(X), np.degrees(V), (mu_i >= 0).astype(float), [0.5, 1.5],
               colors='none', hatches=['....'])
    a.contour(np.degrees(X), np.degrees(V), np.where(np.isfinite(mu_i), mu_i, -1.0), [0.0],
              colors='tab:purple', linestyles=':', linewidths=1.2)
    a.plot([], [], ':', color='tab:purple', lw=1.2,
           label='exact region with the landings (dotted)')
    a.set_xlim(np.degrees(-span), np.degrees(span))
    a.set_xlabel('xi [deg]')
    a.set_ylabel("xi' [deg/s]")
    a.set_title('Fig. 13: stability margin in the phase plane')
    a.legend(fontsize=7, loc='upper right')
    a.grid(alpha=0.3)
    fig.suptitle(title + f'\nFig. 12 model: m = {model.mass:.1f} kg, J = {model.inertia:.2f} '
                 f'kg m^2, l2 = {model.l2:.3f} m, alpha = {np.degrees(model.alpha):.1f} deg, '
                 f'edges l1 = {model.l1[0]:.3f} / {model.l1[1]:.3f} m', fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def stability_map(xi0, xi_dot0, stable, codes, path: Path, title: str = '',
                  model=None) -> None:
    """Plot the result of Fig. 17: the outcome of eq. 82 from each initial state (xi0, xi0').

    ``stable``, ``codes``: (len(xi0), len(xi_dot0)) from synthesis.stability.stability_map
    (codes index stability.OUTCOMES).  With ``model`` (the Fig. 12 model frozen at the same
    instant) its admissible region of eq. 74 is drawn over the map for comparison.
    """
    from matplotlib.colors import ListedColormap
    from ..synthesis.stability import OUTCOMES, STABLE_OUTCOMES
    palette = {'nominal contact': '#2ca02c', 'contact': '#98df8a', 'survived': '#17becf',
               'overturned': '#d62728', 'early contact': '#ff7f0e', 'hard contact': '#ffbb78',
               'fell': '#8c564b', 'undecided': '#7f7f7f'}
    colours = [palette.get(o, '#000000') for o in OUTCOMES]
    x, v = np.degrees(np.asarray(xi0)), np.degrees(np.asarray(xi_dot0))
    fig, ax = plt.subplots(figsize=(8.5, 6))
    ax.imshow(np.asarray(codes).T, origin='lower', aspect='auto', interpolation='nearest',
              cmap=ListedColormap(colours), vmin=-0.5, vmax=len(OUTCOMES) - 0.5,
              extent=_extent(list(x), list(v)))
    for i, o in enumerate(OUTCOMES):
        n = int(np.sum(np.asarray(codes) == i))
        if n:
            ax.plot([], [], 's', color=colours[i], ms=9,
                    label=f"{o} ({n}){' - stable' if o in STABLE_OUTCOMES else ''}")
    if model is not None:
        xi = np.linspace(x[0], x[-1], 400)
        r = np.degrees(model.critical_rate(np.radians(xi)))
        ax.plot(xi, r, 'k--', lw=1, label='Fig. 12 model at t0: eq. 74')
        ax.plot(xi, -r, 'k--', lw=1)
    ax.set_xlabel('xi_0 [deg]')
    ax.set_ylabel("xi_0' [deg/s]")
    ax.set_title(f'Fig. 17: stability of the perturbed gait, {100 * np.mean(stable):.0f} % of '
                 f'the initial states stable (eqs. 82-84)\n{title}', fontsize=9)
    ax.legend(fontsize=7, loc='upper right', framealpha=0.9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def margin_along_synergy(mas, path: Path, title: str = '') -> None:
    """Plot the frozen Fig. 12 margin along the synergy (stability.MarginAlongSynergy).

    Per side (xi > 0, xi < 0): the critical angle xi*, the barrier E_p* - E_p(0) and the
    critical rate of eq. 74 at xi = 0; double support (where the one-foot model does not
    apply) is shaded.
    """
    t = mas.t
    fig, ax = plt.subplots(3, 1, figsize=(10, 8), sharex=True)
    data = ((np.degrees(mas.critical_angle), 'critical angle xi* [deg]'),
            (mas.barrier, 'E_p* - E_p(0) [J]'),
            (np.degrees(mas.critical_rate), "critical rate at xi = 0 [deg/s] (eq. 74)"))
    for a, (y, lab) in zip(ax, data):
        a.plot(t, y[:, 0], 'r-', lw=1.2, label='xi > 0')
        a.plot(t, y[:, 1], 'b-', lw=1.2, label='xi < 0')
        a.fill_between(t, 0, 1, where=~mas.single, color='0.85', alpha=0.6, step='mid',
                       transform=a.get_xaxis_transform(), label='double support')
        a.set_ylabel(lab, fontsize=8)
        a.grid(alpha=0.3)
    ax[0].legend(fontsize=7, ncol=3)
    ax[-1].set_xlabel('t [s] (left anchor in the first half period)')
    fig.suptitle(f'Energy margin along the synergy (Figs. 12-14, frozen coefficients)\n{title}',
                 fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def analytic_synergy(u: np.ndarray, beta: np.ndarray, fits: dict, path: Path,
                     title: str = '') -> None:
    """Plot Fig. 11: the external synergy over a half step with its eq. 58 forms.

    ``u``: half-step times (0 at the anchor's heel strike, 1 at the next), ``beta`` the
    external angles (synthesis.zmp.EXTERNAL_ANGLES), ``fits`` {angle: analytic_synergy.Fit}.
    The upper part (beta_4 = theta, beta_5 = psi) on top, the legs below.
    """
    from ..synthesis.zmp import EXTERNAL_ANGLES
    upper = [a for a, f in fits.items() if f.form in ('beta4', 'beta5')]
    lower = [a for a in fits if a not in upper]
    fig, ax = plt.subplots(2, 1, figsize=(9, 8), sharex=True)
    for a_, names in ((ax[0], upper), (ax[1], lower)):
        for k, name in enumerate(names):
            f = fits[name]
            c = f'C{k}'
            a_.plot(u, np.degrees(beta[:, EXTERNAL_ANGLES.index(name)]), '-', color=c, lw=1.6,
                    label=f'{name} ({f.form}, RMS {math.degrees(f.rms):.2f} deg)')
            a_.plot(u, np.degrees(f(u)), '--', color=c, lw=1.0)
        a_.set_ylabel('angle [deg]')
        a_.grid(alpha=0.3)
        a_.legend(fontsize=7)
    ax[0].set_title('upper part: beta_4 = theta, beta_5 = psi (solid: synergy, dashed: eq. 58)',
                    fontsize=9)
    ax[1].set_title('lower part: the best of beta_1, beta_2, beta_3 for each leg angle',
                    fontsize=9)
    ax[1].set_xlabel('u = t / (T/2) (0: heel strike of the anchor foot)')
    fig.suptitle(f'Analytic presentation of the external synergy (Fig. 11, eq. 58)\n{title}',
                 fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
