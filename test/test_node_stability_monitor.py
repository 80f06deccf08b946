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

"""stability_monitor against the core's margin (eqs. 68-74): node, graph plan, walking graph.

The expected margins are the frozen models of synthesis.stability.margin_along_synergy,
evaluated here for the state the test sends: an IMU built from eq. 25 (the trunk's absolute
pitch B[4, :8] phi with the anchor flat), plus a roll or a rate.
"""

import copy
import math

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import Vector3Stamped
import numpy as np
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import Imu, JointState

from biped_control.blocks.margin import foot_tipping, MarginMonitor, MarginReading
from biped_control.blocks.program import FunctionGenerators
from biped_control.nodes import stability_monitor
from biped_control.nodes.common import QOS_CONTROL, STORE_MAX
from biped_control.nodes.stability_monitor import StabilityMonitor
from biped_control.plant.model import BipedModel, COORDS
from biped_control.run.graph_config import load_graph_config, node_plan
from biped_control.synergy_file import CONTACT_CODES, Synergy
from biped_control.synthesis.stability import margin_along_synergy, PLANES

pytestmark = pytest.mark.ros

PADS = ['l_A', 'l_B', 'l_C', 'r_A', 'r_B', 'r_C']
LOADED = [250.0, 200.0, 200.0, 0.0, 0.0, 0.0]          # the left foot on its three pads
PERIOD_NS = 2_000_000


@pytest.fixture(scope='module')
def level(level_synergies):
    """Return (path, Synergy, the core's frozen models per plane) of the level gait at S = 1."""
    path = level_synergies[1.0]
    syn = Synergy.load(path)
    bm = BipedModel()
    return path, syn, {pl: margin_along_synergy(syn, bm, pl, 'pads', 'inertial') for pl in PLANES}


def _mid_single_support(syn) -> float:
    """Return a time in the middle of a left anchor's flat single support."""
    c = np.asarray(syn.contact)
    idx = np.flatnonzero((np.asarray(syn.anchor) == 0) & (c[:, 1] == CONTACT_CODES['swing'])
                         & (c[:, 0] == CONTACT_CODES['sole']))
    i = int(idx[len(idx) // 2])
    return float(syn.t[i] + 0.25 * (syn.t[1] - syn.t[0]))


def _ns(t: float) -> int:
    return int(round(t * 1e9))


def _stamped(msg, t=None, ns=None):
    ns = _ns(t) if ns is None else ns
    msg.header.stamp.sec, msg.header.stamp.nanosec = ns // 1_000_000_000, ns % 1_000_000_000
    return msg


def _quat(roll: float, pitch: float, yaw: float = 0.0) -> np.ndarray:
    """Return the quaternion (w, x, y, z) of R_z(yaw) R_x(roll) R_y(pitch)."""
    ca, sa = math.cos(roll / 2), math.sin(roll / 2)
    cb, sb = math.cos(pitch / 2), math.sin(pitch / 2)
    q = np.array([ca * cb, sa * cb, ca * sb, sa * sb])
    cz, sz = math.cos(yaw / 2), math.sin(yaw / 2)
    w, x, y, z = q
    return np.array([cz * w - sz * z, cz * x - sz * y, cz * y + sz * x, cz * z + sz * w])


def _matrix(q) -> np.ndarray:
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def _imu_values(roll, pitch, roll_rate, pitch_rate, yaw=0.0):
    """Return (quaternion, gyro in the trunk frame) of the tilt and its rates (no yaw rate)."""
    q = _quat(roll, pitch, yaw)
    rz = np.array([[math.cos(yaw), -math.sin(yaw), 0], [math.sin(yaw), math.cos(yaw), 0],
                   [0, 0, 1]])
    # world angular velocity of R_z R_x(a) R_y(b): a' R_z x + b' R_z R_x(a) y
    omega = rz @ (np.array([roll_rate, 0.0, 0.0])
                  + pitch_rate * np.array([0.0, math.cos(roll), math.sin(roll)]))
    return q, _matrix(q).T @ omega


def _state(syn, t, roll=0.0, roll_rate=0.0, pitch_off=0.0, pitch_rate_off=0.0):
    """Return (joint_states, imu) of the program at t, the anchor tipped by the offsets."""
    q, dq = syn.evaluate(t), syn.evaluate(t, 1)
    row = np.asarray(syn.B[0], float)[4, :8]            # eq. 25, left anchor: psi_abs row
    quat, gyro = _imu_values(roll, float(row @ q) + pitch_off, roll_rate,
                             float(row @ dq) + pitch_rate_off)
    js = _stamped(JointState(name=list(COORDS), position=list(map(float, q)),
                             velocity=list(map(float, dq))), t)
    imu = Imu()
    imu.orientation.w, imu.orientation.x, imu.orientation.y, imu.orientation.z = map(float, quat)
    imu.angular_velocity.x, imu.angular_velocity.y, imu.angular_velocity.z = map(float, gyro)
    return js, _stamped(imu, t)


def _forces(t, values=LOADED, names=PADS):
    return _stamped(JointState(name=list(names), effort=[float(v) for v in values]), t)


def _expected(models, syn, t, xi_frontal, rate_frontal, xi_sagittal=0.0, rate_sagittal=0.0):
    """Return the core's (frontal, sagittal) margins of the anchor state at t (1: no model)."""
    i = FunctionGenerators(syn).sample(t)
    out = []
    for pl, x, v in (('frontal', xi_frontal, rate_frontal),
                     ('sagittal', xi_sagittal, rate_sagittal)):
        m = models[pl]
        out.append(float(m.model(i).margin(x, v)) if m.single[i] and m.stands[i] else 1.0)
    return np.array(out)


def _graph(ctx, *nodes):
    ex = SingleThreadedExecutor(context=ctx)
    for n in nodes:
        ex.add_node(n)
    return ex


def _monitor(ctx, path, **params):
    return StabilityMonitor(context=ctx, parameter_overrides=[
        Parameter('synergy_file', value=str(path))] + [
        Parameter(k, value=v) for k, v in params.items()])


# ---------------------------------------------------------------------------- the core
def test_foot_tipping_is_eq25_without_the_heading(level):
    """foot_tipping: xi_s = pitch - B[4, :8] phi, xi_f = roll, whatever the heading."""
    _, syn, _ = level
    row = np.asarray(syn.B[0], float)[4, :8]
    q, dq = syn.phi[300], syn.dphi[300]
    for yaw in (0.0, 0.3, -1.2):
        quat, gyro = _imu_values(0.02, 0.15 + row @ q, -0.1, 0.4 + row @ dq, yaw)
        xi, rate = foot_tipping(row, q, dq, gyro, quat)
        np.testing.assert_allclose(xi, [0.15, 0.02], atol=1e-12)
        np.testing.assert_allclose(rate, [0.4, -0.1], atol=1e-12)


def test_monitor_on_the_program_and_off_it(level):
    """MarginMonitor: 1 on the nominal state, the core's margin for a tipped one."""
    path, syn, models = level
    mon = MarginMonitor(syn, BipedModel())
    # the nominal tipping: zero while the foot is flat, the programmed roll in heel and toe
    c = np.asarray(syn.contact)[:, 0]
    assert np.abs(mon.nominal_xi[c == CONTACT_CODES['sole']]).max() < 1e-6
    assert np.degrees(np.abs(mon.nominal_xi[c == CONTACT_CODES['heel'], 0]).max()) > 5.0
    single = models['frontal'].single
    assert mon.applies[single, 0].all() and not mon.applies[~single].any()
    assert 0.5 < mon.applies[single, 1].mean() < 0.9          # the ZMP law's ends: sagittal
    t = _mid_single_support(syn)
    js, imu = _state(syn, t)
    args = (js.position, js.velocity, [imu.angular_velocity.x, imu.angular_velocity.y,
                                       imu.angular_velocity.z],
            [imu.orientation.w, imu.orientation.x, imu.orientation.y, imu.orientation.z])
    r = mon.reading(t, *args, forces=LOADED)
    assert r.anchor == 'l' and r.applies.all() and r.unloaded == ()
    np.testing.assert_allclose(r.margin, 1.0, atol=1e-4)
    for xi, rate in ((-0.01, 0.0), (0.02, -0.05), (0.0, 0.08), (0.1, 0.0)):
        js, imu = _state(syn, t, roll=-xi, roll_rate=-rate, pitch_off=-xi, pitch_rate_off=rate)
        args = (js.position, js.velocity, [imu.angular_velocity.x, imu.angular_velocity.y,
                                           imu.angular_velocity.z],
                [imu.orientation.w, imu.orientation.x, imu.orientation.y, imu.orientation.z])
        r = mon.reading(t, *args, forces=[250.0, 0.0, 200.0, 0, 0, 0])
        np.testing.assert_allclose(r.xi, [xi, xi], atol=1e-6)
        np.testing.assert_allclose(r.xi_dot, [rate, -rate], atol=1e-4)
        np.testing.assert_allclose(r.margin, _expected(models, syn, t, xi, rate, xi, -rate),
                                   rtol=1e-4, atol=1e-4)
        assert r.unloaded == ('B',)
    assert r.margin[0] < 0.0                     # beyond the frontal critical angle (2.3 deg)


def test_graph_file_and_plan():
    """graph.stability_monitor: off by default; on, the node is in the plan as an observer."""
    cfg = load_graph_config(None)
    assert cfg['stability_monitor'] is False
    names = [n for _, _, n, _ in node_plan(cfg)]
    assert 'stability_monitor' not in names
    plain = node_plan(cfg)[0][3]['start_state_subscribers']
    cfg['stability_monitor'] = True
    plan = node_plan(cfg)
    mod, cls, name, params = plan[-1]
    assert (mod, cls, name) == ('stability_monitor', 'StabilityMonitor', 'stability_monitor')
    assert params['sync'] is True and params['synergy_file'] == cfg['synergy_file']
    assert plan[0][3]['start_state_subscribers'] == plain + 1
    # an observer: every other node gets what it gets without the monitor
    cfg['stability_monitor'] = False
    without = node_plan(cfg)
    without[0][3]['start_state_subscribers'] += 1
    assert plan[:-1] == without


# ---------------------------------------------------------------------------- the node
class _Bench:
    """A monitor and a probe publishing one tick at a time (the sensors first, then the state)."""

    def __init__(self, ctx, path, syn, spin_until, **params):
        self.node = _monitor(ctx, path, **params)
        self.probe = Node('probe', context=ctx)
        self.pub = {k: self.probe.create_publisher(ty, k, QOS_CONTROL) for k, ty in (
            ('imu', Imu), ('foot_forces', JointState), ('joint_states', JointState))}
        self.got, self.diags = [], []
        self.probe.create_subscription(Vector3Stamped, 'stability_margin', self.got.append,
                                       QOS_CONTROL)
        self.probe.create_subscription(DiagnosticArray, '/diagnostics', self.diags.append,
                                       QOS_CONTROL)
        self.ex = _graph(ctx, self.node, self.probe)
        self.node.report_timer.cancel()        # the test calls report() itself
        self.syn, self.spin = syn, spin_until
        assert spin_until(self.ex, lambda: all(p.get_subscription_count()
                                               for p in self.pub.values())
                          and self.probe.count_publishers('stability_margin'))

    def tick(self, t, **tip):
        """Publish the tick at t (the anchor tipped by ``tip``); return its margins."""
        node, k = self.node, len(self.got) + 1
        js, imu = _state(self.syn, t, **tip)
        self.pub['imu'].publish(imu)
        self.pub['foot_forces'].publish(_forces(t))
        w = imu.angular_velocity
        assert self.spin(self.ex, lambda: node.forces is not None and node.imu is not None
                         and np.array_equal(node.imu[0], [w.x, w.y, w.z])
                         and abs(node.imu[1][0] - imu.orientation.w) < 1e-12)
        self.pub['joint_states'].publish(js)
        assert self.spin(self.ex, lambda: len(self.got) == k)
        m = self.got[-1]
        assert m.header.stamp == js.header.stamp and m.header.frame_id == 'l_foot'
        return np.array([m.vector.x, m.vector.y, m.vector.z])

    def status(self):
        """Return (status, values) of a report."""
        n = len(self.diags)
        self.node.report()
        assert self.spin(self.ex, lambda: len(self.diags) > n)
        st = self.diags[-1].status[0]
        return st, {kv.key: kv.value for kv in st.values}

    def close(self):
        for n in (self.node, self.probe):
            n.destroy_node()


def test_node_publishes_the_margin_and_warns(rclpy_context, level, spin_until):
    """Nominal: margin 1, diagnostics OK; tipped: the core's margin, WARN, then ERROR.

    With ``persistence`` 0 every tick counts (the persistence: the next test).
    """
    path, syn, models = level
    b = _Bench(rclpy_context, path, syn, spin_until, persistence=0.0)
    node, pub, ex, got = b.node, b.pub, b.ex, b.got
    tick, status = b.tick, b.status
    t0 = _mid_single_support(syn)

    v = tick(t0)
    np.testing.assert_allclose(v, 1.0, atol=1e-4)
    st, vals = status()
    assert st.level == DiagnosticStatus.OK and st.message == 'ok', st.message
    assert float(vals['margin']) > 0.999 and vals['anchor'] == 'l'
    # tipped outwards (xi > 0 frontal: the left foot rolls about -x) to 45 % of xi*
    i = FunctionGenerators(syn).sample(t0 + 0.002)
    xs = models['frontal'].critical_angle[i, 0]
    v = tick(t0 + 0.002, roll=-0.45 * xs)
    want = _expected(models, syn, t0 + 0.002, 0.45 * xs, 0.0)
    np.testing.assert_allclose(v[:2], want, rtol=1e-4, atol=1e-4)
    assert 0.0 < v[0] < 0.5 and v[2] == v[0] and v[1] > 0.999
    st, vals = status()
    assert st.level == DiagnosticStatus.WARN and 'frontal' in st.message, st.message
    assert abs(float(vals['min_margin']) - v[0]) < 1e-5 and vals['min_margin_plane'] == 'frontal'
    assert abs(float(vals['xi_frontal']) - 0.45 * xs) < 1e-6
    # a rate beyond the critical one at xi = 0 (eq. 74): outside the region
    rate = 1.5 * models['frontal'].critical_rate[i, 1]
    v = tick(t0 + 0.004, roll_rate=rate)
    want = _expected(models, syn, t0 + 0.004, 0.0, -rate)
    np.testing.assert_allclose(v[:2], want, rtol=1e-4, atol=1e-4)
    assert v[0] < 0.0
    st, vals = status()
    assert st.level == DiagnosticStatus.ERROR and 'outside' in st.message, st.message
    assert int(vals['below_coefficient']) == 2 and int(vals['outside']) == 1
    st, vals = status()                        # the window restarts after each report
    assert st.level == DiagnosticStatus.OK and 'min_margin' not in vals
    # bad messages: rejected, counted; nothing published for them
    bad_imu = copy.deepcopy(_state(syn, t0 + 0.006)[1])
    bad_imu.angular_velocity.x = float('nan')
    pub['imu'].publish(bad_imu)
    pub['foot_forces'].publish(_forces(t0 + 0.006, names=PADS[::-1]))
    js = _state(syn, t0 + 0.006)[0]
    js.header.stamp.nanosec = 1_500_000_000
    pub['joint_states'].publish(js)
    assert spin_until(ex, lambda: node.counters['rejected_messages'] == 3)
    assert node.counters['rejected_imu'] == 1 and node.counters['rejected_joint_states'] == 1
    spin_until(ex, lambda: len(got) > 3, timeout=0.3)
    assert len(got) == 3 and node.ticks == 3
    st, _ = status()
    assert st.level == DiagnosticStatus.WARN and 'rejected' in st.message
    assert not node.set_parameters([Parameter('coefficient', value=1.0)])[0].successful
    assert node.set_parameters([Parameter('coefficient', value=0.2)])[0].successful
    b.close()


def test_a_warning_needs_the_margin_to_stay_low(rclpy_context, level, spin_until):
    """A dip shorter than ``persistence`` is counted and reported OK; a longer one warns."""
    path, syn, models = level
    b = _Bench(rclpy_context, path, syn, spin_until, persistence=0.005)
    t0 = _mid_single_support(syn)
    xs = models['frontal'].critical_angle[FunctionGenerators(syn).sample(t0), 0]
    assert b.tick(t0)[2] > 0.999
    for k in (1, 2):                            # 2 ms below the coefficient: a dip
        assert 0.0 < b.tick(t0 + 0.002 * k, roll=-0.45 * xs)[2] < 0.5
    assert b.tick(t0 + 0.006)[2] > 0.99
    st, vals = b.status()
    assert st.level == DiagnosticStatus.OK, st.message
    assert int(vals['below_coefficient']) == 2 and int(vals['warn_episodes']) == 0
    for k in range(4, 8):                       # 0.008 .. 0.014: 6 ms below it
        b.tick(t0 + 0.002 * k, roll=-0.45 * xs)
    st, vals = b.status()
    assert st.level == DiagnosticStatus.WARN and 'for 0.005 s or more from t = ' in st.message
    assert int(vals['below_coefficient']) == 6 and int(vals['warn_episodes']) == 1
    assert int(vals['error_episodes']) == 0
    b.tick(t0 + 0.016, roll=-0.45 * xs)         # still low: the episode goes on, not a new one
    st, vals = b.status()
    assert st.level == DiagnosticStatus.WARN and int(vals['warn_episodes']) == 1
    b.close()


def test_lock_step_takes_the_inputs_of_its_tick(rclpy_context, level, spin_until):
    """sync: tick t waits for t's imu and foot_forces, in any order; one margin per tick."""
    path, syn, models = level
    node = _monitor(rclpy_context, path, sync=True)
    probe = Node('probe', context=rclpy_context)
    pub = {k: probe.create_publisher(ty, k, QOS_CONTROL)
           for k, ty in (('imu', Imu), ('foot_forces', JointState), ('joint_states', JointState))}
    got = []
    probe.create_subscription(Vector3Stamped, 'stability_margin', got.append, QOS_CONTROL)
    ex = _graph(rclpy_context, node, probe)
    assert spin_until(ex, lambda: all(p.get_subscription_count() for p in pub.values())
                      and probe.count_publishers('stability_margin'))
    t = _mid_single_support(syn)
    i = FunctionGenerators(syn).sample(t)
    xs = models['frontal'].critical_angle[i, 0]
    js, imu = _state(syn, t, roll=-0.3 * xs)
    _, later = _state(syn, t + 0.002, roll=-0.9 * xs)    # the next tick's imu: not used
    pub['joint_states'].publish(js)
    pub['foot_forces'].publish(_forces(t))
    pub['imu'].publish(later)
    spin_until(ex, lambda: bool(got), timeout=0.5)
    assert not got, 'the margin was computed before the imu of its own tick arrived'
    pub['imu'].publish(imu)
    assert spin_until(ex, lambda: len(got) == 1)
    assert got[0].header.stamp == js.header.stamp
    np.testing.assert_allclose([got[0].vector.x, got[0].vector.y],
                               _expected(models, syn, t, 0.3 * xs, 0.0), rtol=1e-4, atol=1e-4)
    # the next tick, its inputs in another order; the repeated tick is not answered again
    js2, imu2 = _state(syn, t + 0.002, roll=-0.9 * xs)
    pub['joint_states'].publish(js)
    pub['imu'].publish(imu2)
    pub['foot_forces'].publish(_forces(t + 0.002))
    pub['joint_states'].publish(js2)
    assert spin_until(ex, lambda: len(got) == 2)
    assert got[1].header.stamp == js2.header.stamp
    assert got[1].vector.x == pytest.approx(
        _expected(models, syn, t + 0.002, 0.9 * xs, 0.0)[0], abs=1e-4)
    assert spin_until(ex, lambda: node.counters['repeated_ticks'] == 1)
    spin_until(ex, lambda: len(got) > 2, timeout=0.3)
    assert len(got) == 2 and node.counters['rejected_messages'] == 0
    for n in (node, probe):
        n.destroy_node()


class Sink:
    """Stands in for the publisher: records the margins and whether one is not finite."""

    def __init__(self):
        """Start with nothing published."""
        self.msgs, self.bad = [], []

    def publish(self, msg) -> None:
        """Record a copy of ``msg``."""
        v = msg.vector
        if not all(math.isfinite(x) for x in (v.x, v.y, v.z)):
            self.bad.append(msg)
        self.msgs.append(copy.deepcopy(msg))


def test_floods_are_counted_and_nothing_non_finite_is_published(rclpy_context, level):
    """Every malformed message counted once; bounded stores; a non-finite reading withheld."""
    path, syn, _ = level
    node = _monitor(rclpy_context, path, sync=True)
    node.pub = Sink()
    t = _mid_single_support(syn)
    base = _ns(t)
    for k in (0, 1):
        js, imu = _state(syn, (base + k * PERIOD_NS) / 1e9)
        node.on_imu(imu)
        node.on_forces(_forces(js.header.stamp.sec + js.header.stamp.nanosec * 1e-9))
        node.on_state(js)
    assert node.ticks == 2 and len(node.pub.msgs) == 2
    n_flood = 20
    js, imu = _state(syn, (base + 2 * PERIOD_NS) / 1e9, roll=0.01)
    forces = _forces(0.0)
    forces.header.stamp = js.header.stamp
    variants = []
    for field in ('position', 'velocity'):
        for v in (float('nan'), float('inf'), 1e308):
            m = copy.deepcopy(js)
            vals = list(getattr(m, field))
            vals[0] = v
            setattr(m, field, vals)
            variants.append((node.on_state, m))
    m = copy.deepcopy(js)
    m.name = ['bogus'] + list(m.name)[1:]
    variants.append((node.on_state, m))
    m = copy.deepcopy(js)
    m.header.stamp.sec = -1
    variants.append((node.on_state, m))
    variants.append((node.on_state, _state(syn, base / 1e9)[0]))          # a late tick
    for v in (float('nan'), float('inf'), 1e308):
        m = copy.deepcopy(imu)
        m.angular_velocity.y = v
        variants.append((node.on_imu, m))
        m = copy.deepcopy(forces)
        m.effort = [v] + list(m.effort)[1:]
        variants.append((node.on_forces, m))
    m = copy.deepcopy(imu)
    m.orientation.w = 0.0
    variants.append((node.on_imu, m))
    m = copy.deepcopy(forces)
    m.effort = list(m.effort)[:5]
    variants.append((node.on_forces, m))
    m = copy.deepcopy(forces)
    m.header.stamp.nanosec = 2_000_000_000
    variants.append((node.on_forces, m))
    # what the good inputs of this tick give, before the flood
    t_js = js.header.stamp.sec + js.header.stamp.nanosec * 1e-9
    want = node.compute(t_js, np.array(js.position), np.array(js.velocity),
                        stability_monitor.check_imu(imu), np.array(forces.effort))
    keys = ('rejected_messages', 'late_states')
    for cb, msg in variants:
        before = sum(node.counters[k] for k in keys)
        for _ in range(n_flood):
            cb(msg)
        assert sum(node.counters[k] for k in keys) - before == n_flood, msg
    for k in range(3 * STORE_MAX):                     # a flood of near-future imu readings
        node.on_imu(_stamped(copy.deepcopy(imu), ns=base + (k + 10) * PERIOD_NS))
    assert all(len(tb) <= STORE_MAX for tb in node.join.tables.values())
    assert len(node.pub.msgs) == 2
    # then the good inputs of the tick give the same margin
    node.on_imu(imu)
    node.on_forces(forces)
    node.on_state(js)
    m = node.pub.msgs[-1]
    assert len(node.pub.msgs) == 3 and m.header.stamp == js.header.stamp
    assert [m.vector.x, m.vector.y] == list(want.margin) and want.margin[0] < 1.0
    # a reading that is not finite is not published, and counted
    node.compute = lambda *a: MarginReading(np.array([float('nan'), 1.0]), np.zeros(2),
                                            np.zeros(2), np.ones(2, bool), 'l', 0)
    js4, imu4 = _state(syn, (base + 3 * PERIOD_NS) / 1e9)
    forces.header.stamp = js4.header.stamp
    node.on_imu(imu4)
    node.on_forces(forces)
    node.on_state(js4)
    assert node.counters['nonfinite_margin'] == 1 and len(node.pub.msgs) == 3
    assert not node.pub.bad
    node.destroy_node()


def test_follows_a_gait_command(rclpy_context, level, level_synergies):
    """After a gait_command the margin comes from the new synergy's frozen models."""
    path, syn, _ = level
    node = _monitor(rclpy_context, path, synergy_library=str(level_synergies[0.9]))
    (new,) = node.library
    cmd = _stamped(Vector3Stamped(), 0.3)
    cmd.vector.x, cmd.vector.y = float(new.meta['S']), float(new.meta['T'])
    from biped_control.nodes.programs import switch_to
    switch_to(node, cmd)
    assert node.switch_time == pytest.approx(syn.period / 2)
    used = []
    for m in node.monitors.values():
        m.reading = (lambda m, orig: lambda *a, **k: used.append(m) or orig(*a, **k))(
            m, m.reading)
    js, _ = _state(syn, 0.1)
    for t in (0.1, 2.0):
        r = node.compute(t, np.array(js.position), np.array(js.velocity),
                         (np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0])), None)
        assert r.finite()
    assert used == [node.monitors[id(node.synergy)], node.monitors[id(new)]]
    node.destroy_node()


def test_help_and_bad_parameters(capsys, tmp_path):
    """--help lists the parameters; a missing file, a bad field or coefficient exit 2."""
    assert stability_monitor.main(['--help']) == 0
    out = capsys.readouterr().out
    for name in ('synergy_file', 'coefficient', 'field', 'edges', 'sync'):
        assert name in out
    assert stability_monitor.main(['--ros-args', '-p',
                                   f'synergy_file:={tmp_path}/missing.npz']) == 2
    assert 'error' in capsys.readouterr().err
    assert stability_monitor.main(['--ros-args', '-p', 'field:=magnetic']) == 2
    assert 'field must be one of' in capsys.readouterr().err
    assert stability_monitor.main(['--ros-args', '-p', 'coefficient:=0.0']) == 2
    assert 'coefficient must lie in' in capsys.readouterr().err


# ---------------------------------------------------------------------------- the graph
@pytest.mark.slow
def test_the_walking_graph_carries_the_margin(level, tmp_path, monkeypatch):
    """launch_graph (composed, lock-step) with stability_monitor: true walks as without it.

    One margin per tick in the bag, its diagnostics carry it, and the joint states are those
    of the graph without the monitor, bit for bit (an observer).
    """
    from biped_control.run.launch_graph import run_composed
    from biped_control.run.recording import read_run
    from biped_control.run.summary import margin_summary
    path, _, _ = level
    statuses = []
    publish = StabilityMonitor.publish_diagnostics

    def spy(self, level=DiagnosticStatus.OK, message='ok', values=None):
        statuses.append((level, message, dict(values or {})))
        return publish(self, level, message, values)
    monkeypatch.setattr(StabilityMonitor, 'publish_diagnostics', spy)
    cfg = load_graph_config(None)
    cfg.update(synergy_file=str(path), out=str(tmp_path), duration=2.0, stability_monitor=True)
    res = run_composed(cfg, log=lambda *a: None, bag_path=tmp_path / 'bag')
    assert res['status'] == 0 and not res['fallen'] and res['ticks'] == 1000
    run = read_run(tmp_path / 'bag')
    m = run['margin']
    assert len(m) == len(run['t']) and np.array_equal(run['tm'], run['t'])   # one per tick
    assert np.all(np.isfinite(m)) and np.array_equal(m[:, 2], m[:, :2].min(axis=1))
    s = margin_summary(m)
    print('stability margin over 2 s of walking:', s)
    assert s['median'] > 0.7 and s['outside'] < 0.2 and s['frontal']['median'] > 0.7
    assert 0.7 < s['frontal']['ticks'] / len(m) < 0.9       # single support: 80 % of the gait
    assert statuses and any('min_margin' in v for _, _, v in statuses)
    # the diagnostics' 1 Hz wall-clock timer samples the count while the 2 s walk steps
    # (over 1 s of wall time at under 2x real time): some sample after the first tick
    assert max(float(v['ticks']) for _, _, v in statuses) > 0
    cfg.update(duration=0.2, stability_monitor=False, bag=True)
    run_composed(cfg, log=lambda *a: None, bag_path=tmp_path / 'plain')
    plain = read_run(tmp_path / 'plain')
    n = len(plain['t'])
    assert n > 90 and np.array_equal(run['q'][:n], plain['q'])
