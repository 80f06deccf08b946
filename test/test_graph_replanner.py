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

"""The synergy_replanner in the composed graph of Fig. 18: a push, the excursion, the return.

(Split from test_graph.py, whose helpers it uses: its library fixture synthesizes three gaits.)
"""

from pathlib import Path

import pytest

from biped_control.run.launch_graph import run_composed
from biped_control.synthesis.synergy import Synergy
from test_graph import _cfg, _step_boundary_after

pytestmark = [pytest.mark.ros, pytest.mark.slow]


@pytest.fixture(scope='module')
def replanner_library(level_synergies, tmp_path_factory):
    """Return the index of a 2 x 2 library: S = 1, 1.05 by T = T0, 1.05 T0 about the nominal.

    The nominal itself (the session's S = 1) and three quick syntheses from its initial state
    (``synthesize_gait ... quick=True``, as ``synthesize_gait --library`` makes them).
    """
    from biped_control.plant.model import BipedModel
    from biped_control.synthesis.replanning import LibraryPoint, SynergyLibrary
    from biped_control.synthesis.synthesize import synthesize_gait
    bm = BipedModel()
    nominal = Synergy.load(level_synergies[1.0])
    T0, T1 = nominal.period, round(1.05 * nominal.period, 4)
    folder = tmp_path_factory.mktemp('replanner_library')
    pts = [LibraryPoint(1.0, T0, Path(level_synergies[1.0]), True)]
    for S, T in ((1.05, T0), (1.0, T1), (1.05, T1)):
        syn, _ = synthesize_gait(bm, 'level', S, T, y0=nominal.meta['Y0'], quick=True)
        path = folder / f'S{S:.3f}_T{T:.4f}.npz'
        syn.save(path)
        pts.append(LibraryPoint(S, T, path, bool(syn.meta['plausible'])))
    SynergyLibrary(pts, 'level').write_index(folder / 'index.json')
    return folder / 'index.json'


def test_the_replanner_reacts_to_a_push_and_returns(level_file, replanner_library, tmp_path):
    """A backward push: the replanner moves S and T (eqs. 53-57) and brings them back (eq. 45).

    A 30 N push backwards on the trunk at 1.6 s makes the external synergy deviate by more
    than the threshold (0.02 rad RMS) in the second single support after it; the replanner
    asks for a longer, slower step (eqs. 53-57: S 1.06, T 1.02 T0), chooses the nearest
    member of the library, (S, T) = (1.05, T0), switches every
    follower to it at the next step boundary and returns to (1, T0) along eq. 45 (return
    steps 4), all through stamped gait commands.  The biped is upright through the excursion
    and the return.  What the measurement says beyond this run (docs/bench/replanner.md):
    with the replanner this biped falls about 2 s after the return, where the compensating
    moments alone keep it walking; no push was found that the replanner saves.
    """
    from biped_control.synthesis.replanning import SynergyLibrary
    lib = SynergyLibrary.from_index(replanner_library)
    assert lib.coverage().complete
    cfg = _cfg(level_file, tmp_path, duration=4.6, bag=False,
               push={'t': 1.6, 'body': 'trunk', 'force': [-30.0, 0.0, 0.0]},
               replanner={'library': str(replanner_library), 'threshold': 0.02})
    res = run_composed(cfg, log=lambda *a: None)
    assert not res['fallen']
    rec = res['replanner']
    assert rec['counters']['rejected_messages'] == 0 and rec['counters']['late_commands'] == 0
    assert rec['coverage']['available'] == 4
    cmds = rec['commands']
    T0 = Synergy.load(level_file).period
    moved = [(c['S'], c['T']) for c in cmds[:-1]]
    assert moved and all((S, T) != (1.0, T0) for S, T in moved)
    assert any(S != 1.0 for S, _ in moved)
    assert (cmds[-1]['S'], cmds[-1]['T']) == (1.0, T0) and cmds[-1]['lambda'] > 0
    dec = rec['decisions'][-1]
    assert dec['p_a'][0] > 1.0 and dec['p_a'][1] > T0            # eqs. 53-57: longer, slower
    # each command sent ahead of its stamp, each switch at a step boundary after it
    for c in cmds:
        assert c['sent'] < c['stamp'] < c['t_switch']
    for a, b in zip(cmds, cmds[1:]):
        assert b['stamp'] > a['t_switch']
    assert cmds[0]['t_switch'] == pytest.approx(_step_boundary_after(cmds[0]['stamp'],
                                                                     level_file))
    # every follower (8 generators, the feedforward, the transducer block, the compensator)
    # made the last switch, back to the nominal, before the end of the run
    assert len(res['switch_times']) == 11
    assert all(t == pytest.approx(cmds[-1]['t_switch']) for t in res['switch_times'].values())
    assert cmds[-1]['t_switch'] + T0 / 2 < 4.6
