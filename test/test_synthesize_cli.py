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

"""The synthesize_gait command line: outputs, the (S, T) map, clear errors on bad input."""

import json
import os
from pathlib import Path
import subprocess
import sys

import pytest
import yaml

from biped_control.params import default_config_path
from biped_control.synthesis.synergy import Synergy

REPO = Path(__file__).resolve().parents[1]


def _run(*args, timeout=300):
    env = dict(os.environ, MPLBACKEND='Agg')
    return subprocess.run([sys.executable, '-m', 'biped_control.synthesis.synthesize', *args],
                          cwd=REPO, env=env, capture_output=True, text=True, timeout=timeout)


@pytest.mark.slow
def test_one_gait_and_a_small_map(tmp_path):
    """One gait and a one-point map write the documented files and exit 0."""
    # level_flat: the cheapest gait to synthesize (each gait's figures: test_synergy.py)
    r = _run('--gait', 'level_flat', '--out', str(tmp_path), '--map', '--map-S', '1.0:1.0:1',
             '--map-T', '1.0:1.0:1')
    assert r.returncode == 0, r.stderr
    for f in ('synergy.npz', 'summary.json', 'phase_plane.png', 'zmp_path.png', 'joints.png',
              'zmp_on_foot.png'):
        assert (tmp_path / 'level_flat' / f).stat().st_size > 0, f
    s = json.loads((tmp_path / 'level_flat' / 'summary.json').read_text())
    assert s['solver']['J'] < 1e-8 and s['plausible']
    # the figures the summary promises: the played-back program's ZMP, Winter's comparison
    assert s['playback_zmp_error_m']['max'] < 1e-3
    assert {'hip', 'knee', 'ankle', 'midstance_knee_deg'} <= set(s['winter'])
    syn = Synergy.load(tmp_path / 'level_flat' / 'synergy.npz')
    assert syn.meta['gait'] == 'level_flat' and syn.phi.shape[1] == 8
    recs = json.loads((tmp_path / 'map' / 'map.json').read_text())
    assert len(recs) == 1 and recs[0]['plausible']
    assert (tmp_path / 'map' / 'st_map.png').stat().st_size > 0
    idx = json.loads((tmp_path / 'index.json').read_text())
    assert 'level_flat' in idx and idx['map']['points'] == 1


@pytest.mark.parametrize('edit, key', [
    (lambda d: d['segments']['thigh'].update(mass_pct=-1.0), 'segments.thigh.mass_pct'),
    (lambda d: d['body'].pop('mass'), 'body.mass'),
    (lambda d: d['transducers'].update(s='wide'), 'transducers.s'),
])
def test_bad_biped_file_exits_2_naming_the_key(tmp_path, edit, key):
    """A bad parameter exits with status 2 and a one-line message naming the key."""
    data = yaml.safe_load(default_config_path().read_text())
    edit(data)
    bad = tmp_path / 'biped.yaml'
    bad.write_text(yaml.safe_dump(data))
    r = _run('--biped', str(bad), '--out', str(tmp_path / 'o'), timeout=60)
    assert r.returncode == 2
    assert key in r.stderr and 'Traceback' not in r.stderr


def test_malformed_gait_file_exits_2(tmp_path):
    """A gait file that is not YAML, or has t_bc >= T/2, fails before any solving."""
    bad = tmp_path / 'gait.yaml'
    bad.write_text('gaits: [unclosed\n')
    r = _run('--gaits', str(bad), '--out', str(tmp_path / 'o'), timeout=60)
    assert r.returncode == 2 and 'not valid YAML' in r.stderr and 'Traceback' not in r.stderr
    data = yaml.safe_load(default_config_path('gait.yaml').read_text())
    data['gaits']['level_flat']['zmp']['t_bc'] = 1.0
    bad.write_text(yaml.safe_dump(data))
    r = _run('--gait', 'level_flat', '--gaits', str(bad), '--out', str(tmp_path / 'o'),
             timeout=60)
    assert r.returncode == 2 and 'gaits.level_flat.zmp.t_bc' in r.stderr
    data = yaml.safe_load(default_config_path('gait.yaml').read_text())
    data['gaits']['level']['biometric']['heel_off'] = 0.1       # before foot flat
    bad.write_text(yaml.safe_dump(data))
    r = _run('--gait', 'level', '--gaits', str(bad), '--out', str(tmp_path / 'o'), timeout=60)
    assert r.returncode == 2 and 'gaits.level.biometric.heel_off' in r.stderr


def test_no_solution_exits_1_with_the_reason(tmp_path):
    """An impossible (S, T) exits with status 1 and says why."""
    r = _run('--gait', 'level', '-S', '3.0', '--no-plots', '--out', str(tmp_path), timeout=120)
    assert r.returncode == 1
    assert 'no plausible periodic solution' in r.stderr and 'Traceback' not in r.stderr


@pytest.mark.slow
def test_library_on_a_tiny_grid(tmp_path):
    """--library: two quick synergies, their index and the coverage printed (eqs. 45-67)."""
    from biped_control.synthesis.replanning import SynergyLibrary
    r = _run('--gait', 'none', '--library', '--library-gait', 'level_flat', '--library-S',
             '0.95:1.0:2', '--library-T', '0.987:0.987:1', '--out', str(tmp_path), '-q')
    assert r.returncode == 0, r.stderr
    assert 'library coverage: 2 of 2 grid points plausible; S 0.95..1, T 0.987..0.987 s' \
        in r.stdout, r.stdout
    lib = SynergyLibrary.from_index(tmp_path / 'library' / 'index.json')
    cov = lib.coverage()
    assert cov.available == ((0.95, 0.987), (1.0, 0.987)) and cov.complete
    syn = Synergy.load(lib.nearest(0.95, 0.987).path)
    assert syn.meta['S'] == pytest.approx(0.95) and len(syn.t) == 200      # quick
    # no gait synthesized: no top-level index.json of our own ("the gaits are synthesized")
    assert not (tmp_path / 'index.json').exists()
    r = _run('--gait', 'none', '--library', '--library-S', '0.9:1.1:x', '--out',
             str(tmp_path), timeout=60)
    assert r.returncode == 2 and 'LO:HI:N' in r.stderr
