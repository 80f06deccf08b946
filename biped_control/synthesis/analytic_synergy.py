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

"""The analytic presentation of the external synergy: eq. 58 and Fig. 11.

Vukobratovic & Stepanenko, Mathematical Biosciences 15 (1972), after eq. 57: the ideal external
synergy beta° "does change sufficiently smoothly, so that an acceptable analytical
approximation can be adopted for its presentation" (eq. 58), with t the time over one half
step (``u = t / (T/2)`` in [0, 1) here, from the heel strike of the anchor foot)::

    beta_1(u) = A sin(pi u + phi_0) + A_0
    beta_2(u) = -B / exp([2 (u - u_0)]^2) + B_0
    beta_3(u) = -C / exp([a (u - u_0)]^2)
    beta_4(u) = D sin(pi u)                      beta_4 = theta
    beta_5(u) = E sin(2 pi u + phi°) + E_0       beta_5 = psi

beta_1..beta_3 are the "lower part" (the legs), beta_4 and beta_5 the upper part.  The paper's
model has fewer leg angles than this biped's; which leg angle takes which form is not printed,
so :func:`present` fits each of the external leg angles (``synthesis.zmp.EXTERNAL_ANGLES``)
with each of the three lower-part forms and keeps the best, and fits beta_4 = ``legs_roll``
(theta, the frontal tilt) and beta_5 = ``trunk_pitch_abs`` (the trunk's absolute pitch, psi
plus the pelvis) with theirs.  The forms with a sine are linear in their coefficients (least
squares); the Gaussians are fitted with scipy's ``least_squares`` from a grid of starts.

The paper then puts these forms into eqs. 47, 51, 55 and 56, so that B_S(t) and B_T(t) need
not be stored.  This package keeps the stored synergies and their differences instead
(:mod:`biped_control.synthesis.replanning`: exact for every (S, T) of the library); the
analytic forms are the presentation of Fig. 11 and a measure of how well eq. 58's simple
shapes describe this gait (the fit's RMS per angle).  Command line::

    python -m biped_control.synthesis.analytic_synergy --synergy FILE --out DIR

writes ``fig11.png`` (each angle over the half step with its fitted form) and
``analytic_synergy.json`` (the coefficients and RMS errors).
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
import json
import math
from pathlib import Path
import sys

import numpy as np
from scipy.optimize import least_squares

from ..synergy_file import Synergy
from .zmp import EXTERNAL_ANGLES

#: The eq. 58 forms by name: (formula, parameter names).
FORMS = {
    'beta1': ('A sin(pi u + phi0) + A0', ('A', 'phi0', 'A0')),
    'beta2': ('-B exp(-[2 (u - u0)]^2) + B0', ('B', 'u0', 'B0')),
    'beta3': ('-C exp(-[a (u - u0)]^2)', ('C', 'a', 'u0')),
    'beta4': ('D sin(pi u)', ('D',)),
    'beta5': ('E sin(2 pi u + phi) + E0', ('E', 'phi', 'E0')),
}
LOWER_FORMS = ('beta1', 'beta2', 'beta3')
#: The upper part of eq. 58 in this biped's external angles.
UPPER = {'beta4': 'legs_roll', 'beta5': 'trunk_pitch_abs'}
#: The external leg angles (the anchor foot's own pitch and roll are zero in the program).
LEG_ANGLES = ('anchor_shank_pitch', 'anchor_thigh_pitch', 'pelvis_pitch', 'swing_thigh_pitch',
              'swing_shank_pitch', 'swing_foot_pitch')


def evaluate(form: str, params: dict, u: np.ndarray) -> np.ndarray:
    """Return the eq. 58 form ``form`` (beta1 .. beta5) with ``params`` at half-step times u."""
    u = np.asarray(u, dtype=float)
    p = params
    if form == 'beta1':
        return p['A'] * np.sin(math.pi * u + p['phi0']) + p['A0']
    if form == 'beta2':
        return -p['B'] * np.exp(-(2.0 * (u - p['u0'])) ** 2) + p['B0']
    if form == 'beta3':
        return -p['C'] * np.exp(-(p['a'] * (u - p['u0'])) ** 2)
    if form == 'beta4':
        return p['D'] * np.sin(math.pi * u)
    if form == 'beta5':
        return p['E'] * np.sin(2.0 * math.pi * u + p['phi']) + p['E0']
    raise ValueError(f'form must be one of {list(FORMS)}, got {form!r}')


@dataclass(frozen=True)
class Fit:
    """One eq. 58 form fitted to one angle: its parameters and the RMS error [rad]."""

    angle: str
    form: str
    params: dict
    rms: float
    amplitude: float          #: peak-to-peak of the angle over the half step [rad]

    def __call__(self, u) -> np.ndarray:
        """Return the fitted form at half-step times ``u``."""
        return evaluate(self.form, self.params, u)


def _sine(u: np.ndarray, y: np.ndarray, w: float, offset: bool) -> tuple[float, float, float]:
    """Least squares of y = a sin(w u) + b cos(w u) (+ c): return (amplitude, phase, offset)."""
    cols = [np.sin(w * u), np.cos(w * u)] + ([np.ones_like(u)] if offset else [])
    coef, *_ = np.linalg.lstsq(np.stack(cols, axis=1), y, rcond=None)
    a, b = coef[0], coef[1]
    return float(math.hypot(a, b)), float(math.atan2(b, a)), float(coef[2]) if offset else 0.0


def _gaussian(u: np.ndarray, y: np.ndarray, form: str) -> dict:
    """Fit the Gaussian form 'beta2' or 'beta3' by least squares from a grid of starts."""
    names = FORMS[form][1]
    best = None
    depth = float(np.max(y) - np.min(y)) or 1.0
    for u0 in np.linspace(0.0, 1.0, 9):
        for sign in (1.0, -1.0):          # a dip (B, C > 0) or a bump (B, C < 0)
            if form == 'beta2':
                x0 = [sign * depth, u0, float(np.max(y) if sign > 0 else np.min(y))]
            else:
                x0 = [sign * depth, 3.0, u0]

            def res(x, form=form):
                return evaluate(form, dict(zip(names, x)), u) - y
            r = least_squares(res, x0, method='lm', max_nfev=400)
            if best is None or r.cost < best.cost:
                best = r
    return dict(zip(names, map(float, best.x)))


def fit(angle: str, u: np.ndarray, y: np.ndarray, form: str) -> Fit:
    """Fit eq. 58's ``form`` to the samples ``y`` [rad] of ``angle`` at half-step times ``u``."""
    u, y = np.asarray(u, dtype=float), np.asarray(y, dtype=float)
    if form == 'beta1':
        A, phi, A0 = _sine(u, y, math.pi, True)
        params = {'A': A, 'phi0': phi, 'A0': A0}
    elif form == 'beta4':                 # D sin(pi u): one coefficient
        s = np.sin(math.pi * u)
        params = {'D': float(s @ y / (s @ s))}
    elif form == 'beta5':
        E, phi, E0 = _sine(u, y, 2.0 * math.pi, True)
        params = {'E': E, 'phi': phi, 'E0': E0}
    elif form in ('beta2', 'beta3'):
        params = _gaussian(u, y, form)
    else:
        raise ValueError(f'form must be one of {list(FORMS)}, got {form!r}')
    err = evaluate(form, params, u) - y
    return Fit(angle, form, params, float(np.sqrt(np.mean(err ** 2))), float(np.ptp(y)))


def half_step(syn: Synergy) -> tuple[np.ndarray, np.ndarray]:
    """Return (u, beta): the first half step of the synergy (left anchor), u = t / (T/2)."""
    t = np.asarray(syn.t, dtype=float)
    first = t < 0.5 * syn.period
    return t[first] / (0.5 * syn.period), np.asarray(syn.beta, dtype=float)[first]


def present(syn: Synergy) -> dict:
    """Return {angle: Fit}: eq. 58 fitted to the synergy's external angles over a half step.

    beta_4 and beta_5 to theta and psi (:data:`UPPER`); each external leg angle
    (:data:`LEG_ANGLES`) with the best of beta_1, beta_2, beta_3 (smallest RMS).
    """
    u, beta = half_step(syn)
    out = {}
    for form, angle in UPPER.items():
        out[angle] = fit(angle, u, beta[:, EXTERNAL_ANGLES.index(angle)], form)
    for angle in LEG_ANGLES:
        y = beta[:, EXTERNAL_ANGLES.index(angle)]
        out[angle] = min((fit(angle, u, y, f) for f in LOWER_FORMS), key=lambda f: f.rms)
    return out


def main(argv=None) -> int:
    """Command line: fit eq. 58 to a synergy; write Fig. 11 and the coefficients."""
    ap = argparse.ArgumentParser(prog='analytic_synergy', description=(
        'The analytic presentation of the external synergy (eq. 58, Fig. 11 of Vukobratovic & '
        'Stepanenko, Mathematical Biosciences 15, 1972).'))
    ap.add_argument('--synergy', default='out/synergy/level/synergy.npz')
    ap.add_argument('--out', default='out/analytic_synergy')
    args = ap.parse_args(argv)
    try:
        syn = Synergy.load(args.synergy)
    except (OSError, ValueError) as exc:
        print(f'analytic_synergy: error: {exc}', file=sys.stderr)
        return 2
    fits = present(syn)
    out = Path(args.out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        print(f'analytic_synergy: error: --out {out}: not a folder that can be made ({exc})',
              file=sys.stderr)
        return 2
    rec = {a: {'form': f.form, 'formula': FORMS[f.form][0], 'params': f.params,
               'rms_deg': math.degrees(f.rms), 'amplitude_deg': math.degrees(f.amplitude)}
           for a, f in fits.items()}
    (out / 'analytic_synergy.json').write_text(json.dumps(
        {'synergy': str(args.synergy), 'S': syn.meta.get('S'), 'T': syn.period,
         'angles': rec}, indent=2))
    from ..run import plots
    u, beta = half_step(syn)
    plots.analytic_synergy(u, beta, fits, out / 'fig11.png',
                           f"{syn.meta.get('gait', '')} S = {syn.meta.get('S', 1):g}, "
                           f'T = {syn.period:g} s')
    for a, r in rec.items():
        print(f"{a:20s} {r['form']}  RMS {r['rms_deg']:.2f} deg of {r['amplitude_deg']:.1f} deg")
    print(f'-> {out}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
