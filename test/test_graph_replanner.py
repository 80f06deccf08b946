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

"""The synergy_replanner in the composed graph of Fig. 18: a push it saves, the return.

(Split from test_graph.py, whose helpers it uses: its library fixture synthesizes three gaits.)
"""

from pathlib import Path

import pytest

from biped_control.run.launch_graph import run_composed
from biped_control.synthesis.synergy import Synergy
from test_graph import _cfg, _step_boundary_after

pytestmark = [pytest.mark.ros, pytest.mark.slow]

#: A push backwards on the trunk at 1.6 s that the compensating moments alone do not absorb
#: on the shipped path (compensation: transducer): the biped falls at about 6 s.
PUSH = {'t': 1.6, 'body': 'trunk', 'force': [-60.0, 0.0, 0.0]}


@pytest.fixture(scope='module')
def replanner_library(level_synergies, tmp_path_factory):
    """Return the index of a cross of synergies about the nominal (S, T) = (1, T0).

    S = 0.9 and 1.1 at T0, T = 0.9 T0 and 1.1 T0 at S = 1: the neighbours the family of
    eq. 52 takes its B_S and B_T from by central differences.  The nominal and S = 0.9 are
    the session's (conftest.level_synergies); three quick syntheses from the nominal's
    initial state (``synthesize_gait ... quick=True``, as ``synthesize_gait --library`` makes
    them).
    """
    from biped_control.plant.model import BipedModel
    from biped_control.synthesis.replanning import LibraryPoint, SynergyLibrary
    from biped_control.synthesis.synthesize import synthesize_gait
    bm = BipedModel()
    nominal = Synergy.load(level_synergies[1.0])
    T0 = nominal.period
    folder = tmp_path_factory.mktemp('replanner_library')
    pts = [LibraryPoint(1.0, T0, Path(level_synergies[1.0]), True),
           LibraryPoint(0.9, T0, Path(level_synergies[0.9]), True)]
    for S, T in ((1.1, T0), (1.0, round(0.9 * T0, 4)), (1.0, round(1.1 * T0, 4))):
        syn, _ = synthesize_gait(bm, 'level', S, T, y0=nominal.meta['Y0'], quick=True)
        path = folder / f'S{S:.3f}_T{T:.4f}.npz'
        syn.save(path)
        pts.append(LibraryPoint(S, T, path, bool(syn.meta['plausible'])))
    SynergyLibrary(pts, 'level').write_index(folder / 'index.json')
    return folder / 'index.json'


def test_the_replanner_saves_a_push_the_compensation_alone_does_not(
        level_file, replanner_library, tmp_path):
    """A backward push of 60 N: alone the biped falls; the replanner moves (S, T) and returns.

    The shipped graph (compensating moments on the transducer path) falls at about 6 s
    after the push.  With the replanner (its defaults: the criterion of eqs. 53-57 over the
    anchor leg's pitch angles, threshold 0.015 rad, hold 8 steps) the external synergy's
    deviation passes the threshold in the first single support after the push; eqs. 53-57
    ask for a much shorter step at about the same period (p^A about (0.74, T0)), the
    generators switch to the library's nearest, (0.9, T0), at the next step boundary and come
    back to (1, T0) along eq. 45, all through stamped gait commands; the biped walks the 15 s.
    What the measurement says beyond this run (which pushes, which phases, forward pushes):
    docs/bench/replanner.md.
    """
    from biped_control.synthesis.replanning import SynergyLibrary
    lib = SynergyLibrary.from_index(replanner_library)
    assert len(lib.coverage().available) == 5            # not a full grid
    alone = run_composed(_cfg(level_file, tmp_path / 'alone', duration=7.0, bag=False,
                              push=PUSH), log=lambda *a: None)
    assert alone['fallen'] and 3.0 < alone['fall_time'] < 7.0, alone['fall_time']
    cfg = _cfg(level_file, tmp_path / 'replanner', duration=15.0, bag=False, push=PUSH,
               replanner={'library': str(replanner_library)})
    res = run_composed(cfg, log=lambda *a: None)
    assert not res['fallen'] and res['fall_time'] is None and res['ticks'] == 7500
    rec = res['replanner']
    assert rec['counters']['rejected_messages'] == 0 and rec['counters']['late_commands'] == 0
    assert rec['coverage']['available'] == 5
    cmds = rec['commands']
    T0 = Synergy.load(level_file).period
    moved = [(c['S'], c['T']) for c in cmds[:-1]]
    assert moved and all(S < 1.0 for S, _ in moved), moved           # a shorter step
    assert (cmds[-1]['S'], cmds[-1]['T']) == (1.0, T0) and cmds[-1]['lambda'] > 0
    # the decision the first command carries out: the newest before its switch
    dec = [d for d in rec['decisions'] if d['t'] < cmds[0]['t_switch']][-1]
    assert 1.6 < dec['t'] and dec['p_a'][0] < 0.9, dec
    # each command sent ahead of its stamp, each switch at a step boundary after it
    for c in cmds:
        assert c['sent'] < c['stamp'] < c['t_switch']
    for a, b in zip(cmds, cmds[1:]):
        assert b['stamp'] > a['t_switch']
    assert cmds[0]['t_switch'] == pytest.approx(_step_boundary_after(cmds[0]['stamp'],
                                                                     level_file))
    # every follower (8 generators, the feedforward, the transducer block, the compensator)
    # made the last switch, back to the nominal, long before the end of the run
    assert len(res['switch_times']) == 11
    assert all(t == pytest.approx(cmds[-1]['t_switch']) for t in res['switch_times'].values())
    assert cmds[-1]['t_switch'] < 5.0
