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

"""transducer_feedback and compensator in a real rclpy graph, against the core computation."""

import math

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
import numpy as np
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import Imu, JointState

from biped_control.blocks.compensation import GyroCompensation
from biped_control.blocks.program import FunctionGenerators
from biped_control.plant.model import BipedModel, COORDS
from biped_control.nodes import compensator, transducer_feedback
from biped_control.nodes.common import QOS_CONTROL
from biped_control.nodes.compensator import CompensatorNode
from biped_control.nodes.programs import FEEDBACK_FIELDS
from biped_control.nodes.transducer_feedback import TransducerFeedback
from biped_control.synthesis.synergy import Synergy
from biped_control.blocks.transducer import (acceleration_sensitivities, forces_from_moments,
                                             moments_from_forces, solve_increments)
from biped_control.synthesis.zmp import ZmpDynamics

pytestmark = pytest.mark.ros


def _single_support_sample(syn):
    """Return (index, stamp) of a left-anchor single-support sample in the middle."""
    a, anc = np.asarray(syn.alpha), np.asarray(syn.anchor)
    idx = np.where((a > 0.999) & (anc == 0))[0]
    i = int(idx[len(idx) // 2])
    dt = syn.t[1] - syn.t[0]
    return i, float(syn.t[i] + 0.25 * dt)


def _stamped(msg, t):
    ns = int(round(t * 1e9))
    msg.header.stamp.sec, msg.header.stamp.nanosec = ns // 1_000_000_000, ns % 1_000_000_000
    return msg


def _states(syn, t, dq_offset=0.0):
    return _stamped(JointState(name=list(COORDS), position=list(map(float, syn.evaluate(t))),
                               velocity=[float(v) + dq_offset for v in syn.evaluate(t, 1)]), t)


def _imu(pitch, roll, wy):
    """Return an Imu message for a trunk pitched about y then rolled about x (small angles)."""
    cp, sp, cr, sr = math.cos(pitch / 2), math.sin(pitch / 2), math.cos(roll / 2), \
        math.sin(roll / 2)
    m = Imu()
    # q = q_pitch(y) * q_roll(x)
    m.orientation.w, m.orientation.x = cp * cr, cp * sr
    m.orientation.y, m.orientation.z = sp * cr, -sp * sr
    m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z = 0.01, wy, 0.0
    return m


def _ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def _fb(values, names=FEEDBACK_FIELDS):
    """Return a transducer_feedback message (FEEDBACK_FIELDS by name, values in effort)."""
    return JointState(name=list(names), effort=[float(v) for v in values])


PADS = ['l_A', 'l_B', 'l_C', 'r_A', 'r_B', 'r_C']


def _forces(values, names=PADS):
    """Return a foot_forces message (the six pads by name, forces in effort)."""
    return JointState(name=list(names), effort=[float(v) for v in values])


def _compensator_inputs(ctx, cn, spin_until):
    """Return (probe, imu, feedback and state publishers, received dM, executor) around cn."""
    probe = Node('probe', context=ctx)
    imu = probe.create_publisher(Imu, 'imu', QOS_CONTROL)
    fb = probe.create_publisher(JointState, 'transducer_feedback', QOS_CONTROL)
    states = probe.create_publisher(JointState, 'joint_states', QOS_CONTROL)
    got = []
    probe.create_subscription(JointState, 'compensation', got.append, QOS_CONTROL)
    ex = _graph(ctx, cn, probe)
    assert spin_until(ex, lambda: imu.get_subscription_count() and fb.get_subscription_count()
                      and states.get_subscription_count()
                      and probe.count_publishers('compensation'))
    return probe, imu, fb, states, got, ex


def _graph(ctx, *nodes):
    ex = SingleThreadedExecutor(context=ctx)
    for n in nodes:
        ex.add_node(n)
    return ex


def test_transducer_feedback_matches_the_core(rclpy_context, synergy_file, spin_until):
    """Nominal and perturbed pad forces give eq. 35's moments and eq. 38's increments."""
    syn = Synergy.load(synergy_file)
    bm = BipedModel()
    td = bm.params.transducers
    i, t = _single_support_sample(syn)
    p = (syn.zmp[i] - syn.anchor_pos[i])[:2]
    coeffs = acceleration_sensitivities(ZmpDynamics(bm), syn.phi[i], syn.dphi[i], 'l',
                                        syn.anchor_pos[i], p=syn.zmp[i]).coefficients()
    tf = TransducerFeedback(context=rclpy_context, parameter_overrides=[
        Parameter('synergy_file', value=str(synergy_file))])
    probe = Node('probe', context=rclpy_context)
    forces = probe.create_publisher(JointState, 'foot_forces', QOS_CONTROL)
    states = probe.create_publisher(JointState, 'joint_states', QOS_CONTROL)
    got, diags = [], []
    probe.create_subscription(JointState, 'transducer_feedback', got.append, QOS_CONTROL)
    probe.create_subscription(DiagnosticArray, '/diagnostics', diags.append, QOS_CONTROL)
    ex = _graph(rclpy_context, tf, probe)
    assert spin_until(ex, lambda: forces.get_subscription_count() and
                      states.get_subscription_count() and
                      probe.count_publishers('transducer_feedback'))
    W = float(np.sum(bm.analysis.body_mass)) * 9.81
    nominal = forces_from_moments(W, 0.0, 0.0, td.d1, td.d2, td.s, point=p)
    perturbed = nominal + np.array([30.0, -20.0, 12.0])
    unloaded = np.array([nominal[0] + nominal[1] - 2.0, 2.0, nominal[2]])    # B unloaded
    for k, fl in enumerate((nominal, perturbed, unloaded)):
        forces.publish(_forces([*map(float, fl), 0.0, 0.0, 0.0]))
        states.publish(_states(syn, t))
        assert spin_until(ex, lambda: len(got) == k + 1)
        m = got[-1]
        assert list(m.name) == list(FEEDBACK_FIELDS) and len(m.effort) == 7
        assert _ns(m.header.stamp) == int(round(t * 1e9))          # the tick's stamp
        Mx, My = moments_from_forces(*fl, td.d1, td.d2, td.s, point=p)
        ddpsi, ddtheta = solve_increments(Mx, My, coeffs)
        expect = [Mx, My, Mx, My, ddpsi, ddtheta, 0.0 if k == 2 else 1.0]
        np.testing.assert_allclose(m.effort, expect, rtol=1e-7, atol=1e-7)
    np.testing.assert_allclose(got[0].effort[:6], 0.0, atol=1e-7)     # nominal: no increments
    assert abs(got[1].effort[4]) > 1e-3
    tf._diagnostics()
    assert spin_until(ex, lambda: any(s.message == 'B unloaded' for d in diags
                                      for s in d.status))
    st = [s for d in diags for s in d.status if s.message == 'B unloaded'][-1]
    assert st.level == DiagnosticStatus.WARN
    # bad messages are rejected and counted; the node keeps its last good forces
    forces.publish(_forces([1.0] * 5, names=PADS[:5]))
    forces.publish(_forces([float('nan')] * 6))
    bad = _states(syn, t)
    bad.name[0] = 'nose'
    states.publish(bad)
    assert spin_until(ex, lambda: tf.counters['rejected_messages'] == 3)
    np.testing.assert_allclose(tf.forces[:3], unloaded)
    states.publish(_states(syn, t))
    assert spin_until(ex, lambda: len(got) == 4)
    for n in (tf, probe):
        n.destroy_node()


def test_compensator_paths_match_the_reference(rclpy_context, synergy_file, spin_until):
    """Auto mode: transducer path while loaded, gyro path when a pad unloads; zeros disabled."""
    syn = Synergy.load(synergy_file)
    i, t = _single_support_sample(syn)
    cn = CompensatorNode(context=rclpy_context, parameter_overrides=[
        Parameter('synergy_file', value=str(synergy_file)), Parameter('mode', value='auto')])
    probe, imu, fb, states, got, ex = _compensator_inputs(rclpy_context, cn, spin_until)
    ref = GyroCompensation(syn)
    fg = FunctionGenerators(syn, 0.0)

    def tick(k, msg):
        states.publish(msg)
        assert spin_until(ex, lambda: len(got) == k)
        m = got[-1]
        assert list(m.name) == list(COORDS) and m.header.stamp == msg.header.stamp
        return np.array(m.effort)

    # transducer path (all loaded)
    imu_msg = _imu(0.02, -0.01, 0.05)
    imu.publish(imu_msg)
    fb.publish(_fb([1.0, 2.0, 1.0, 2.0, 0.3, -0.2, 1.0]))
    assert spin_until(ex, lambda: cn.feedback is not None and cn.imu is not None)
    js = _states(syn, t, dq_offset=0.02)
    t = js.header.stamp.sec + js.header.stamp.nanosec * 1e-9     # the stamp's time exactly
    dM = tick(1, js)
    expect = -ref.p.gain * ref.comp['l'].moments_from_increments(0.3, -0.2, t=t, gain=1.0)
    np.testing.assert_allclose(dM, expect, rtol=1e-9, atol=1e-9)
    assert cn.path == 'transducer' and np.abs(dM).max() > 1e-3
    # a pad unloads: the gyro path
    fb.publish(_fb([1.0, 2.0, 1.0, 2.0, 0.3, -0.2, 0.0]))
    assert spin_until(ex, lambda: cn.feedback[6] == 0.0)
    dM = tick(2, js)
    o, w = imu_msg.orientation, imu_msg.angular_velocity
    q = np.array(js.position)
    dq = np.array(js.velocity)
    expect = ref.moments(t, 'l', q, dq, np.array([w.x, w.y, w.z]),
                         np.array([o.w, o.x, o.y, o.z]), fg, t)
    np.testing.assert_allclose(dM, expect, rtol=1e-9, atol=1e-9)
    assert cn.path == 'gyro' and np.abs(dM).max() > 1e-3
    # disabled: zeros
    cn.set_parameters([Parameter('enabled', value=False)])
    np.testing.assert_array_equal(tick(3, js), 0.0)
    cn.set_parameters([Parameter('enabled', value=True), Parameter('mode', value='transducer')])
    np.testing.assert_array_equal(tick(4, js), 0.0)        # transducer mode, pad unloaded
    assert cn.counters['gyro_ticks'] == 1 and cn.counters['transducer_ticks'] == 1
    # bad messages: rejected, counted, last good data kept
    bad_imu = _imu(0.0, 0.0, float('nan'))
    imu.publish(bad_imu)
    fb.publish(_fb([0.0] * 6))
    fb.publish(_fb([0.0] * 6 + [0.5]))
    fb.publish(_fb([0.0] * 7, names=[f'x{k}' for k in range(7)]))     # unknown fields
    short = _states(syn, t)
    short.velocity = short.velocity[:3]
    states.publish(short)
    assert spin_until(ex, lambda: cn.counters['rejected_messages'] == 5)
    assert cn.feedback[6] == 0.0 and np.isfinite(cn.imu[0]).all()
    assert len(got) == 4
    assert not cn.set_parameters([Parameter('mode', value='bogus')])[0].successful
    for n in (cn, probe):
        n.destroy_node()


def test_auto_mode_in_the_chain(rclpy_context, synergy_file, spin_until):
    """transducer_feedback -> compensator: an unloaded pad switches 'auto' to the gyro path."""
    syn = Synergy.load(synergy_file)
    bm = BipedModel()
    td = bm.params.transducers
    i, t = _single_support_sample(syn)
    over = [Parameter('synergy_file', value=str(synergy_file))]
    tf = TransducerFeedback(context=rclpy_context, parameter_overrides=over)
    cn = CompensatorNode(context=rclpy_context,
                         parameter_overrides=over + [Parameter('mode', value='auto')])
    probe = Node('probe', context=rclpy_context)
    forces = probe.create_publisher(JointState, 'foot_forces', QOS_CONTROL)
    imu = probe.create_publisher(Imu, 'imu', QOS_CONTROL)
    states = probe.create_publisher(JointState, 'joint_states', QOS_CONTROL)
    got = []
    probe.create_subscription(JointState, 'compensation', got.append, QOS_CONTROL)
    ex = _graph(rclpy_context, tf, cn, probe)
    assert spin_until(ex, lambda: states.get_subscription_count() >= 2
                      and forces.get_subscription_count() and imu.get_subscription_count()
                      and cn.get_publishers_info_by_topic('transducer_feedback')
                      and probe.count_publishers('compensation'))
    p = (syn.zmp[i] - syn.anchor_pos[i])[:2]
    W = float(np.sum(bm.analysis.body_mass)) * 9.81
    loaded = forces_from_moments(W, 0.0, 0.0, td.d1, td.d2, td.s, point=p) + [20.0, 0.0, 0.0]
    imu.publish(_imu(0.01, 0.0, 0.0))
    forces.publish(_forces([*map(float, loaded), 0.0, 0.0, 0.0]))
    for k in (1, 2):        # the second tick uses the first tick's feedback
        states.publish(_states(syn, t))
        assert spin_until(ex, lambda: len(got) == k and cn.feedback is not None)
    assert cn.path == 'transducer'
    forces.publish(_forces([float(loaded[0]), 0.0, float(loaded[2]), 0, 0, 0]))
    for k in (3, 4):
        states.publish(_states(syn, t))
        assert spin_until(ex, lambda: len(got) == k)
    assert cn.path == 'gyro' and cn.feedback[6] == 0.0 and tf.unloaded == ('B',)
    for n in (tf, cn, probe):
        n.destroy_node()


@pytest.mark.parametrize('module', [transducer_feedback, compensator])
def test_help_and_bad_parameters(module, capsys, tmp_path):
    """--help lists the parameters and exits 0; a missing file or a bad mode exits 2."""
    assert module.main(['--help']) == 0
    out = capsys.readouterr().out
    assert 'synergy_file' in out and 't0' in out
    assert module.main(['--ros-args', '-p', f'synergy_file:={tmp_path}/missing.npz']) == 2
    assert 'error' in capsys.readouterr().err
    if module is compensator:
        assert module.main(['--ros-args', '-p', 'mode:=bogus']) == 2
        assert 'mode must be one of' in capsys.readouterr().err


def test_feedback_blocks_follow_a_gait_command(rclpy_context, synergy_file, synergy09_file,
                                               spin_until):
    """After a gait_command both blocks compute with the new synergy's nominal values."""
    from geometry_msgs.msg import Vector3Stamped
    lib = [Parameter('synergy_library', value=str(synergy09_file))]
    base = [Parameter('synergy_file', value=str(synergy_file))]
    new = [Parameter('synergy_file', value=str(synergy09_file))]
    gyro = [Parameter('mode', value='gyro')]
    tf = TransducerFeedback(context=rclpy_context, parameter_overrides=base + lib)
    comp = CompensatorNode(context=rclpy_context, parameter_overrides=base + lib + gyro)
    ref_tf = {k: TransducerFeedback(context=rclpy_context, parameter_overrides=o)
              for k, o in (('old', base), ('new', new))}
    ref_comp = {k: CompensatorNode(context=rclpy_context, parameter_overrides=o + gyro)
                for k, o in (('old', base), ('new', new))}
    probe = Node('probe', context=rclpy_context)
    cmd = probe.create_publisher(Vector3Stamped, 'gait_command', QOS_CONTROL)
    ex = _graph(rclpy_context, tf, comp, probe)
    assert spin_until(ex, lambda: cmd.get_subscription_count() >= 2)
    v = _stamped(Vector3Stamped(), 0.3)
    v.vector.x, v.vector.y = 0.9, 1.0
    cmd.publish(v)
    assert spin_until(ex, lambda: tf.switch_time is not None and comp.switch_time is not None)
    assert tf.switch_time == comp.switch_time == 0.5       # the step boundary after 0.3 s
    syn = Synergy.load(synergy_file)
    forces = np.array([250.0, 200.0, 180.0, 30.0, 20.0, 10.0])
    imu = _imu(0.05, -0.02, 0.3)
    for node in (comp, *ref_comp.values()):
        node.on_imu(imu)
    # before the switch: the old synergy's values; after the blend's midpoint: the new one's
    for t, which in ((0.31, 'old'), (0.74, 'old'), (0.76, 'new'), (1.6, 'new')):
        q, dq = syn.evaluate(t), syn.evaluate(t, 1)
        np.testing.assert_allclose(tf.compute(t, forces)[1],
                                   ref_tf[which].compute(t, forces)[1], rtol=1e-12)
        np.testing.assert_allclose(comp.compute(t, q, dq, 'gyro'),
                                   ref_comp[which].compute(t, q, dq, 'gyro'), rtol=1e-12)
    assert not np.allclose(ref_tf['old'].compute(1.6, forces)[1],
                           ref_tf['new'].compute(1.6, forces)[1])
    for n in (tf, comp, probe, *ref_tf.values(), *ref_comp.values()):
        n.destroy_node()


def test_synced_compensator_takes_the_inputs_of_its_tick(rclpy_context, synergy_file,
                                                         spin_until):
    """sync: dM of tick t is computed from t's state, imu and feedback, in any arrival order."""
    syn = Synergy.load(synergy_file)
    _, t = _single_support_sample(syn)
    over = [Parameter('synergy_file', value=str(synergy_file)), Parameter('mode', value='auto')]
    cn = CompensatorNode(context=rclpy_context, parameter_overrides=over + [
        Parameter('sync', value=True)])
    ref = CompensatorNode(context=rclpy_context, parameter_overrides=over)
    probe, imu, fb, states, got, ex = _compensator_inputs(rclpy_context, cn, spin_until)
    later = _stamped(_imu(0.3, 0.1, 2.0), t + 0.002)          # the next tick's imu: not used
    now_imu = _stamped(_imu(0.05, -0.02, 0.3), t)
    feedback = _stamped(_fb([1.0, 2.0, 1.0, 2.0, 0.3, -0.2, 0.0]), t)   # a pad unloaded: gyro
    states.publish(_states(syn, t))
    fb.publish(feedback)
    imu.publish(later)
    spin_until(ex, lambda: bool(got), timeout=0.5)           # all three delivered by now
    assert not got, 'dM was computed before the imu of its own tick arrived'
    assert cn.counters['rejected_messages'] == 0
    imu.publish(now_imu)                                     # the tick is complete now
    assert spin_until(ex, lambda: len(got) == 1)
    assert _ns(got[0].header.stamp) == int(round(t * 1e9))
    ref.on_imu(now_imu)
    ref.on_feedback(feedback)
    q, dq = syn.evaluate(t), syn.evaluate(t, 1)
    st = got[0].header.stamp
    np.testing.assert_allclose(got[0].effort, ref.compute(st.sec + st.nanosec * 1e-9, q, dq,
                                                          ref.choose_path()),
                               rtol=1e-12, atol=1e-12)
    assert cn.path == 'gyro' and np.max(np.abs(got[0].effort)) > 0.0
    for n in (cn, ref, probe):
        n.destroy_node()
