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

"""Eq. 58 and Fig. 11: the analytic presentation of the external synergy."""

import json
import math

import numpy as np
import pytest

from biped_control.synergy_file import Synergy
from biped_control.synthesis import analytic_synergy as an
from biped_control.synthesis.zmp import EXTERNAL_ANGLES

U = np.linspace(0.0, 1.0, 200, endpoint=False)
TRUE = {
    'beta1': {'A': 0.3, 'phi0': -0.7, 'A0': 0.05},
    'beta2': {'B': 0.4, 'u0': 0.55, 'B0': 0.1},
    'beta3': {'C': -0.25, 'a': 4.0, 'u0': 0.3},
    'beta4': {'D': 0.02},
    'beta5': {'E': 0.05, 'phi': 1.1, 'E0': 0.2},
}


@pytest.mark.parametrize('form', sorted(TRUE))
def test_each_form_recovers_the_parameters_it_was_made_with(form):
    """Samples written out by hand from eq. 58's formulas give back their coefficients."""
    p = TRUE[form]
    u = U
    if form == 'beta1':
        y = p['A'] * np.sin(math.pi * u + p['phi0']) + p['A0']
    elif form == 'beta2':
        y = -p['B'] * np.exp(-(2 * (u - p['u0'])) ** 2) + p['B0']
    elif form == 'beta3':
        y = -p['C'] * np.exp(-(p['a'] * (u - p['u0'])) ** 2)
    elif form == 'beta4':
        y = p['D'] * np.sin(math.pi * u)
    else:
        y = p['E'] * np.sin(2 * math.pi * u + p['phi']) + p['E0']
    f = an.fit('x', u, y, form)
    assert f.rms < 1e-8
    for k, v in p.items():
        if form == 'beta3' and k == 'a':          # only a^2 enters the form
            assert abs(abs(f.params[k]) - v) < 1e-6
        else:
            assert abs(f.params[k] - v) < 1e-6, (k, f.params)
    np.testing.assert_allclose(f(u), y, atol=1e-8)


def test_a_form_that_does_not_fit_says_so_in_its_rms():
    """A Gaussian dip presented as D sin(pi u) leaves a residual of its own size."""
    y = -0.3 * np.exp(-(6 * (U - 0.5)) ** 2)
    assert an.fit('x', U, y, 'beta4').rms > 0.05
    assert an.fit('x', U, y, 'beta3').rms < 1e-8


def test_the_level_synergy_presented(level_synergies):
    """Theta is eq. 58's D sin(pi u) to a fifth of its swing; each leg angle its best form.

    The stored RMS is the residual's, and no other lower form fits that angle better.
    """
    syn = Synergy.load(level_synergies[1.0])
    fits = an.present(syn)
    assert set(fits) == set(an.UPPER.values()) | set(an.LEG_ANGLES)
    u, beta = an.half_step(syn)
    assert u.min() == 0.0 and u.max() < 1.0 and len(u) == len(syn.t) // 2
    th = fits['legs_roll']
    assert th.form == 'beta4' and th.rms < 0.2 * th.amplitude
    assert fits['trunk_pitch_abs'].form == 'beta5'
    for name in an.LEG_ANGLES:
        y = beta[:, EXTERNAL_ANGLES.index(name)]
        f = fits[name]
        assert f.form in an.LOWER_FORMS
        assert abs(f.rms - np.sqrt(np.mean((f(u) - y) ** 2))) < 1e-12
        assert f.rms <= min(an.fit(name, u, y, g).rms for g in an.LOWER_FORMS) + 1e-12
        assert f.rms < 0.25 * f.amplitude, (name, f.rms, f.amplitude)


def test_command_line_writes_fig11_and_the_coefficients(level_synergies, tmp_path, capsys):
    """The command writes fig11.png and analytic_synergy.json; a bad file: one line, exit 2."""
    assert an.main(['--synergy', str(level_synergies[1.0]), '--out', str(tmp_path)]) == 0
    assert (tmp_path / 'fig11.png').stat().st_size > 10_000
    rec = json.loads((tmp_path / 'analytic_synergy.json').read_text())
    assert rec['angles']['legs_roll']['form'] == 'beta4'
    assert rec['angles']['legs_roll']['formula'] == 'D sin(pi u)'
    capsys.readouterr()
    assert an.main(['--synergy', str(tmp_path / 'none.npz'), '--out', str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith('analytic_synergy: error:')
    (tmp_path / 'a_file').write_text('')
    assert an.main(['--synergy', str(level_synergies[1.0]), '--out',
                    str(tmp_path / 'a_file')]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and '--out' in err[0]
