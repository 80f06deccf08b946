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

"""The synergy file: the nominal synergy over one period, as every block loads it.

:class:`Synergy` holds the samples, the program's quintic Hermite segments
(:meth:`Synergy.evaluate`: what the function generators play), the loads, the sensitivity
matrices and the biped it was made for; docs/synergy_format.md gives the format.  Loading a
file needs only NumPy: the solver that writes it (synthesis.synergy, eqs. 1-18) is not
imported.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Version of the file format (docs/synergy_format.md); 3 records the biped it was made for.
FORMAT_VERSION = 3

#: Contact phase codes of the synergy's ``contact`` array (anchor foot, other foot): Fig. 5's
#: phases a (heel), b (whole foot), c (toes), and no contact.
#: 'flat' and 'sole' are both the whole-foot phase b; they differ in the analysis kinematics
#: (biped_control.synthesis.zmp.ZmpDynamics.place): the foot held flat, or the pelvis held level.
CONTACT_CODES = {'heel': -1, 'flat': 0, 'toe': 1, 'swing': 2, 'sole': 3}

CONTACT_NAMES = {v: k for k, v in CONTACT_CODES.items()}


@dataclass
class Synergy:
    """The complete nominal synergy over one period T (file format: docs/synergy_format.md).

    Arrays are sampled at ``t`` (n samples over [0, T)); coordinate order ``COORDS`` for phi,
    ``EXTERNAL_ANGLES`` (biped_control.synthesis.zmp) for beta.  ``series`` holds the Fourier
    coefficients of all 8 internal coordinates over T (a0 (8,), a (K, 8), b (K, 8)) so that each
    function generator can produce its phi_j(t) and two derivatives exactly and independently.
    """

    meta: dict
    t: np.ndarray
    phi: np.ndarray
    dphi: np.ndarray
    ddphi: np.ndarray
    beta: np.ndarray
    dbeta: np.ndarray
    ddbeta: np.ndarray
    zmp: np.ndarray
    zmp_model: np.ndarray
    anchor: np.ndarray          #: 0 = left foot is the anchor, 1 = right
    anchor_pos: np.ndarray
    alpha: np.ndarray           #: share of the ground reaction on the anchor foot
    loads: np.ndarray           #: F_Lj(t), (n, 8) drive torques along the program
    A: np.ndarray               #: (n, 8, 10) sensitivity matrix of eq. 28
    B: np.ndarray               #: (2, 10, 10) eq. 25 for the left / right anchor
    contact: np.ndarray         #: (n, 2) contact phase codes (CONTACT_CODES) of anchor, other
    ddphi_end: np.ndarray       #: (2, 8) phi'' just before T/2 and T (left limits, see below)

    ARRAYS = ('t', 'phi', 'dphi', 'ddphi', 'beta', 'dbeta', 'ddbeta', 'zmp', 'zmp_model',
              'anchor', 'anchor_pos', 'alpha', 'loads', 'A', 'B', 'contact', 'ddphi_end')

    def __post_init__(self):
        """Precompute the quintic Hermite segments of the program (see :meth:`evaluate`)."""
        n = len(self.t)
        h = self.period / n
        p0, v0, a0 = self.phi, self.dphi * h, self.ddphi * h * h
        p1, v1, a1 = (np.roll(x, -1, axis=0) for x in (p0, v0, a0))
        # coefficients of s^0..s^5 on each segment [t_i, t_i + h], s = (t - t_i) / h
        c = np.empty((n, 6, self.phi.shape[1]))
        c[:, 0], c[:, 1], c[:, 2] = p0, v0, 0.5 * a0
        c[:, 3] = 10 * (p1 - p0) - 6 * v0 - 4 * v1 - 1.5 * a0 + 0.5 * a1
        c[:, 4] = -15 * (p1 - p0) + 8 * v0 + 7 * v1 + 1.5 * a0 - a1
        c[:, 5] = 6 * (p1 - p0) - 3 * v0 - 3 * v1 - 0.5 * a0 + 0.5 * a1
        # at each support exchange (T/2, T) the ZMP equations change their anchor and psi'',
        # theta'' may jump: the segments ending there take the left limits as end values
        for seg, end in ((n // 2 - 1, 0), (n - 1, 1)):
            a1e = self.ddphi_end[end] * h * h
            d = a1e - a1[seg]
            c[seg, 3] += 0.5 * d
            c[seg, 4] -= d
            c[seg, 5] += 0.5 * d
        self._hermite = c
        self._by_power = np.ascontiguousarray(np.moveaxis(c, 1, 0))   # (6, n, 8)
        self._h = h

    @property
    def period(self) -> float:
        """Return T."""
        return float(self.meta['T'])

    def save(self, path) -> None:
        """Write the synergy as a NumPy .npz archive with a JSON ``meta`` entry."""
        import json
        arrays = {k: getattr(self, k) for k in self.ARRAYS}
        np.savez_compressed(path, meta=np.array(json.dumps(self.meta)), **arrays)

    @classmethod
    def load(cls, path) -> 'Synergy':
        """Read a synergy written by :meth:`save`; raise ValueError with the reason if invalid."""
        import json
        try:
            with np.load(path, allow_pickle=False) as z:
                meta = json.loads(str(z['meta']))
                arrays = {k: np.array(z[k]) for k in cls.ARRAYS}
        except (OSError, KeyError, ValueError) as exc:
            raise ValueError(f'{path}: not a biped_control synergy file ({exc})') from None
        if meta.get('format_version') != FORMAT_VERSION:
            raise ValueError(f'{path}: synergy format {meta.get("format_version")}, '
                             f'expected {FORMAT_VERSION} (synthesize it again)')
        return cls(meta=meta, **arrays)

    def check_biped(self, params, what: str = 'the model') -> None:
        """Raise ValueError unless the synergy was made for the biped ``params`` describes.

        ``params`` is a :class:`biped_control.params.BipedParams` (e.g. ``BipedModel().params``);
        the synergy's ``meta['biped']`` holds the fingerprint of the one it was synthesized
        for (:func:`biped_control.params.fingerprint`).  A program, its loads and its
        sensitivities are those of one mechanism: played on another they are wrong.
        """
        from .params import fingerprint
        made = self.meta.get('biped', {})
        have = fingerprint(params)
        if made.get('fingerprint') != have:
            raise ValueError(
                f"synergy made for the biped {made.get('fingerprint')} (mass "
                f"{made.get('mass')} kg, height {made.get('height')} m, "
                f"{made.get('source')}); {what} is {have} (mass {params.body_mass:g} kg, "
                f'height {params.height:g} m, {params.source}): synthesize it for this biped')

    def evaluate(self, t, nu: int = 0, index=slice(None)) -> np.ndarray:
        """Return phi (or its nu-th derivative, nu <= 2) at times t: what the generators play.

        The program is the piecewise quintic Hermite interpolant of the stored samples
        (phi, phi', phi'' at every sample time, periodic in T): C2, exact at the samples, and
        between them within the samples' own accuracy (the summary's ``playback`` figures
        measure the ZMP law it keeps on a 1 kHz grid).  ``index`` selects coordinates (an int
        gives one coordinate: the shape of t).
        """
        if nu not in (0, 1, 2):
            raise ValueError('nu must be 0, 1 or 2')
        tt = np.asarray(t, dtype=float)
        x = np.mod(tt, self.period) / self._h
        i = np.minimum(np.floor(x).astype(int), len(self.t) - 1)
        c = self._by_power[:, i][..., index]               # (6, ...) or (6, ..., k)
        s = x - i
        if c.ndim > s.ndim + 1:
            s = s[..., None]
        if nu == 0:
            out = c[5]
            for k in (4, 3, 2, 1, 0):
                out = out * s + c[k]
        elif nu == 1:
            out = ((((5 * c[5] * s + 4 * c[4]) * s + 3 * c[3]) * s + 2 * c[2]) * s
                   + c[1]) / self._h
        else:
            out = (((20 * c[5] * s + 12 * c[4]) * s + 6 * c[3]) * s + 2 * c[2]) / self._h ** 2
        return out
