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

"""The replanning block and the synergy_replanner node (eqs. 41-45, 53-57).

A 3 x 3 library of synergies made of the level_flat gait's real leg programs and a known
upper body (test_replanning's construction, with the contact phases of a walk) stands in for
one synthesized ahead.  The node is fed the joint states of the motion at another (S, T) of
the library: it must choose that member (against a brute-force search of the criterion over
the family and over the library's synergies), then bring the generators back to the nominal
(S, T) by eq. 45, one step boundary after the other, through stamped gait commands.
"""

from __future__ import annotations

import math

from geometry_msgs.msg import Vector3Stamped
import numpy as np
import pytest
from sensor_msgs.msg import Imu, JointState

from biped_control.blocks.replanner import Replanner, ReplannerParams, STANCE_LEG_ANGLES
from biped_control.blocks.schedule import GaitSchedule
from biped_control.plant.model import COORDS
from biped_control.synergy_file import CONTACT_CODES
from biped_control.synthesis import replanning as rp
from biped_control.synthesis.zmp import EXTERNAL_ANGLES

GRID_S = (0.9, 1.0, 1.1)
GRID_T = (0.9, 1.0, 1.1)
N_HALF = 100
NOMINAL = (1.0, 1.0)


def _contact(n: int) -> np.ndarray:
    """Return the contact phases of a walk: heel, sole (the other foot swinging), toe."""
    c = np.zeros((n, 2), int)
    u = (np.arange(n) % (n // 2)) / (n // 2)             # phase within the half step
    sole_or_toe = np.where(u < 0.8, CONTACT_CODES['sole'], CONTACT_CODES['toe'])
    c[:, 0] = np.where(u < 0.2, CONTACT_CODES['heel'], sole_or_toe)
    c[:, 1] = np.where((u >= 0.2) & (u < 0.9), CONTACT_CODES['swing'], CONTACT_CODES['toe'])
    return c


@pytest.fixture(scope='module')
def library(tmp_path_factory):
    """Write the 3 x 3 library and its index; return (folder, {(S, T): path})."""
    from test_replanning import _fake_synergy
    from biped_control.plant.model import BipedModel
    from biped_control.synthesis.zmp import ZmpDynamics
    bm = BipedModel()
    zd = ZmpDynamics(bm)
    Bpair = np.stack([zd.external_matrix('l'), zd.external_matrix('r')])
    folder = tmp_path_factory.mktemp('replanner_library')
    pts, files = [], {}
    for T in GRID_T:
        for S in GRID_S:
            syn = _fake_synergy(bm, Bpair, S, T)
            syn.contact = _contact(len(syn.t))
            syn.A = np.tile(np.eye(8, 10), (len(syn.t), 1, 1))
            sub = folder / f'S{S:.3f}_T{T:.3f}'
            sub.mkdir()
            syn.save(sub / 'synergy.npz')
            files[(S, T)] = sub / 'synergy.npz'
            pts.append(rp.LibraryPoint(S, T, sub / 'synergy.npz', True))
    rp.SynergyLibrary(pts, 'level_flat').write_index(folder / 'index.json')
    return folder, files


def _block(library, **kw):
    from biped_control.synergy_file import Synergy
    folder, files = library
    lib = rp.SynergyLibrary.from_index(folder / 'index.json')
    syns = {k: Synergy.load(p) for k, p in files.items()}
    return Replanner(syns[NOMINAL], lib, list(syns.values()), 0.0, ReplannerParams(**kw)), syns


def _feed(block, motion, t_from, t_to, dt=0.002):
    """Feed the block the joint states of ``motion`` (a synergy) played from clock 0."""
    for t in np.arange(t_from, t_to, dt):
        block.observe(float(t), motion.evaluate(t), motion.evaluate(t, 1))


def _brute_force_library(block, syns):
    """Return the library member whose own beta is nearest the window (eqs. 41-42 by search)."""
    t, _, beta, dbeta = block.window()
    best, J_best = None, math.inf
    for key, s in syns.items():
        a = (np.mod(t, s.period) >= s.period / 2).astype(int)
        B = s.B[a][:, :, :8]
        b = np.einsum('kij,kj->ki', B, s.evaluate(t))
        db = np.einsum('kij,kj->ki', B, s.evaluate(t, 1))
        J = rp.criterion(beta, dbeta, b, db, block.p.c0, block.p.c1)
        if J < J_best:
            best, J_best = key, J
    return best


@pytest.mark.parametrize('target', [(0.9, 1.0), (1.1, 0.9), (1.0, 1.1), (0.9, 0.9)])
def test_the_decision_is_the_measured_member(library, target):
    """A motion at another (S, T): the block chooses it, as brute-force searches do."""
    block, syns = _block(library, threshold=0.01, window=0.1)
    motion = syns[target]
    # the first half step's flat single support is 0.1..0.4 s of the nominal (T = 1)
    _feed(block, motion, 0.0, 0.3)
    assert block.deviation > 0.01 and block.triggered(0.298)
    # eqs. 53-57 about p°: the minimum of J over the linearized family (eqs. 41-42, 52),
    # found here by a brute-force search of J on a grid, without the normal equations
    p_lin = block.fit(relinearize=0)
    t, tg, beta, dbeta = block.window()
    fam = block.families[NOMINAL].at(tg)     # the first half step: tg from its heel strike
    # over the block's angles (ReplannerParams.angles: the anchor leg's pitch by default)
    names = block.p.fit_angles()
    assert names == STANCE_LEG_ANGLES
    cols = [EXTERNAL_ANGLES.index(a) for a in names]
    fam, beta, dbeta = fam.angle_subset(names), beta[:, cols], dbeta[:, cols]
    from test_replanning import _grid_search
    best, res = _grid_search(lambda p: fam.criterion(p, beta, dbeta, block.p.c0, block.p.c1),
                             NOMINAL, 0.3, n=41, levels=4)
    assert np.all(np.abs(p_lin - best) <= res + 1e-9), (p_lin, best)
    # with the approximation steps about the nearest stored synergy: the member measured,
    # which is also the library synergy of the smallest J (a brute-force search of them)
    p_a = block.fit()
    assert np.all(np.abs(p_a - target) < 0.01), (p_lin, p_a)
    assert _brute_force_library(block, syns) == target
    dec = block.decide(0.298, 'test')
    assert dec is not None
    assert (dec.commands[0].S, dec.commands[0].T) == target


def test_no_decision_on_the_nominal_motion(library):
    """The nominal motion: no deviation, no trigger; the fit is p° itself."""
    block, syns = _block(library, threshold=0.01)
    _feed(block, syns[NOMINAL], 0.0, 0.3)
    assert block.deviation < 1e-9 and not block.triggered(0.298)
    np.testing.assert_allclose(block.fit(), NOMINAL, atol=1e-3)   # linear interpolation


def test_the_return_to_nominal_by_eq45(library):
    """The plan: p^A at the next step, then eq. 45's working points, p° at the end."""
    n = 4
    block, syns = _block(library, threshold=0.01, return_steps=n, lead=0.05)
    _feed(block, syns[(0.9, 0.9)], 0.0, 0.3)
    dec = block.decide(0.298, 'test')
    assert dec is not None
    rs = rp.ReturnSchedule(dec.p_a, NOMINAL, n, coverage=block.coverage)
    want = [block.lib.nearest(*p) for p in rs.steps(n)[:-1]] + [block.lib.point(*NOMINAL)]
    want = [(q.S, q.T) for q in want]
    # consecutive equal working points make one command; the first is p^A's nearest synergy
    dedup = [w for k, w in enumerate(want) if k == 0 or w != want[k - 1]]
    cmds = dec.commands
    assert [(c.S, c.T) for c in cmds] == dedup
    assert cmds[0].stamp == pytest.approx(0.298 + 0.05) and cmds[0].send_at == pytest.approx(0.298)
    assert (cmds[-1].S, cmds[-1].T) == NOMINAL and cmds[0].lam == 0.0
    assert all(b.lam > a.lam for a, b in zip(cmds, cmds[1:]))
    # play the block's clock: commands go out lead before their stamps, each switch at a step
    # boundary after its stamp, as every follower's schedule (blocks.schedule) places it
    follower = GaitSchedule(syns[NOMINAL], 0.0)
    sent = []
    for t in np.arange(0.3, 6.0, 0.002):
        t = float(t)
        for c in block.due(t):
            assert c.stamp - t == pytest.approx(0.05, abs=0.0025) and c.stamp > t
            assert follower.request(c.stamp, block.find(c.S, c.T)) == pytest.approx(c.t_switch)
            sent.append(c)
        block.observe(t, syns[NOMINAL].evaluate(t), syns[NOMINAL].evaluate(t, 1))
    assert [(c.S, c.T) for c in sent] == dedup
    # a switch at each of consecutive step boundaries (a point repeated: one step longer)
    assert sent[0].t_switch == pytest.approx(0.5)
    for a, b in zip(sent, sent[1:]):
        assert b.t_switch > a.t_switch
        assert b.stamp > a.t_switch                # stamped after the switch before it
    assert block.current(6.0) == NOMINAL and block.lam(6.0) == 1.0 and not block.plan
    # then hold_steps (8 by default) steps without a trigger, whatever the deviation
    end = sent[-1].t_switch + 0.5
    assert block.hold_until == pytest.approx(end + block.p.hold_steps * 0.5, abs=0.003)
    assert block.lam(sent[0].t_switch + 0.01) == 0.0
    assert block.counters['commands'] == len(dedup) and block.counters['late_commands'] == 0


def test_late_commands_are_retimed(library):
    """A command found past its time is re-timed with the rest: the walk still ends on p°."""
    block, syns = _block(library, threshold=0.01, return_steps=2, lead=0.05)
    _feed(block, syns[(0.9, 1.1)], 0.0, 0.3)
    dec = block.decide(0.298, 'test')
    assert dec is not None and len(dec.commands) >= 2
    first = block.due(0.298)
    assert len(first) == 1
    late = dec.commands[1].stamp - 0.001      # the node missed the ticks it was due at
    out = block.due(late)
    assert block.counters['late_commands'] == 1
    assert out and out[0].stamp == pytest.approx(late + 0.05)
    rest = []
    for t in np.arange(late, 8.0, 0.002):
        rest += block.due(float(t))
    assert (([out[0]] + rest)[-1].S, ([out[0]] + rest)[-1].T) == NOMINAL


def test_singular_window_and_coverage(library):
    """A window that does not determine (S, T), and p° outside the coverage, make no plan."""
    block, syns = _block(library, threshold=0.01, min_samples=2)
    _feed(block, syns[(0.9, 1.0)], 0.098, 0.104)            # two samples at the start
    assert len(block.window()[0]) >= 2
    block.fit = lambda: (_ for _ in ()).throw(rp.SingularSystemError('test'))
    assert block.decide(0.104) is None and block.counters['singular'] == 1
    from biped_control.synergy_file import Synergy
    folder, files = library
    lib = rp.SynergyLibrary.from_files([files[k] for k in files if k[0] != 1.1])
    syns = {k: Synergy.load(p) for k, p in files.items()}
    other = Replanner(syns[(1.1, 1.0)], lib, list(syns.values()))
    assert 'outside' in other.suspended
    _feed(other, syns[(0.9, 1.0)], 0.0, 0.3)
    assert not other.triggered(0.298)


# ---------------------------------------------------------------------------------------------
# the node


def _stamped(msg, t):
    ns = int(round(t * 1e9))
    msg.header.stamp.sec, msg.header.stamp.nanosec = ns // 1_000_000_000, ns % 1_000_000_000
    return msg


def _state(syn, t):
    return _stamped(JointState(name=list(COORDS), position=[float(x) for x in syn.evaluate(t)],
                               velocity=[float(x) for x in syn.evaluate(t, 1)]), t)


@pytest.mark.ros
def test_node_sends_the_plan_and_counts_bad_messages(library, rclpy_context, spin_until,
                                                     tmp_path):
    """The node: the commands of the decision on the wire, bad messages counted, its record.

    The record (what launch_graph's summary carries) is also written to ``result_file`` when
    the node ends, as launch_graph sets it in processes mode.
    """
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.parameter import Parameter

    from biped_control.nodes.common import QOS_CONTROL
    from biped_control.nodes.synergy_replanner import SynergyReplanner
    from biped_control.synergy_file import Synergy
    folder, files = library
    node = SynergyReplanner(context=rclpy_context, parameter_overrides=[
        Parameter('synergy_file', value=str(files[NOMINAL])),
        Parameter('library', value=str(folder / 'index.json')),
        Parameter('threshold', value=0.01), Parameter('return_steps', value=2),
        Parameter('min_samples', value=40),
        Parameter('angles', value=''),      # all ten angles: the fake motion is in the family
        Parameter('result_file', value=str(tmp_path / 'replanner_result.json'))])
    probe = Node('probe', context=rclpy_context)
    states = probe.create_publisher(JointState, 'joint_states', QOS_CONTROL)
    imu = probe.create_publisher(Imu, 'imu', QOS_CONTROL)
    margin = probe.create_publisher(Vector3Stamped, 'stability_margin', QOS_CONTROL)
    cmd = probe.create_publisher(Vector3Stamped, 'gait_command', QOS_CONTROL)
    got = []
    probe.create_subscription(Vector3Stamped, 'gait_command', got.append, QOS_CONTROL)
    ex = SingleThreadedExecutor(context=rclpy_context)
    ex.add_node(node)
    ex.add_node(probe)
    try:
        assert spin_until(ex, lambda: states.get_subscription_count() and
                          imu.get_subscription_count() and margin.get_subscription_count()
                          and probe.count_publishers('gait_command') >= 2)
        motion = Synergy.load(files[(0.9, 1.0)])
        bad_state = _state(motion, 0.0)
        bad_state.position[2] = float('nan')
        bad_imu = _stamped(Imu(), 0.0)
        bad_imu.orientation.w = 2.0                     # not a unit quaternion
        bad_margin = _stamped(Vector3Stamped(), 0.0)
        bad_margin.vector.z = float('inf')
        bad_cmd = Vector3Stamped()
        bad_cmd.vector.x, bad_cmd.vector.y = 0.77, 1.0  # no synergy for it
        for m, pub in ((bad_state, states), (bad_imu, imu), (bad_margin, margin),
                       (bad_cmd, cmd)):
            pub.publish(m)
        assert spin_until(ex, lambda: node.counters['rejected_messages'] >= 4)
        # one state at a time, each taken before the next: a burst of 300 overflows the queues
        # (depth 100), the node then takes about 250 and the wait below ran to its time-out
        for k, t in enumerate(np.arange(0.0, 0.6, 0.002)):
            states.publish(_state(motion, float(t)))
            spin_until(ex, lambda: node.block.counters['ticks'] > k)
        spin_until(ex, lambda: len(got) >= 3 and node.block.counters['ticks'] >= 300)
        assert len(got) >= 3, (len(got), node.block.counters, node.counters)
    finally:
        ex.shutdown()
        node.destroy_node()
        probe.destroy_node()
    ours = [m for m in got if (m.vector.x, m.vector.y) != (0.77, 1.0)]
    assert (ours[0].vector.x, ours[0].vector.y) == (0.9, 1.0)
    stamps = [m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for m in ours]
    assert stamps == sorted(stamps)
    c = node.counters
    for k in ('rejected_joint_states', 'rejected_imu', 'rejected_stability_margin',
              'rejected_gait_command'):
        assert c[k] == 1, (k, c)
    assert node.block.counters['decisions'] == 1 and c['own_commands'] >= 1
    rec = node.record()
    import json
    assert json.loads((tmp_path / 'replanner_result.json').read_text()) == \
        json.loads(json.dumps(rec))
    assert rec['decisions'][0]['p_a'][0] == pytest.approx(0.9, abs=0.03)
    assert rec['coverage']['available'] == 9


def test_the_criterion_angles_are_checked():
    """``angles`` names external angles (eq. 25); an unknown one is a ValueError naming it."""
    assert ReplannerParams().fit_angles() == STANCE_LEG_ANGLES
    assert ReplannerParams(angles='').fit_angles() == ()
    assert ReplannerParams(angles=' anchor_foot_pitch, ').fit_angles() == ('anchor_foot_pitch',)
    with pytest.raises(ValueError, match='anchor_toe_pitch'):
        ReplannerParams(angles='anchor_foot_pitch,anchor_toe_pitch')
