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

"""Tests of biped_control.blocks.servo: lag discretisation, saturation, equivalent input K_j."""

import math

import numpy as np
import pytest

from biped_control.blocks.servo import (equivalent_input, load_shares, PneumaticServo,
                                        ServoParams, stance_command, valve_demand)

J_LEG = 2.5        # kg m^2, a swinging leg about the hip
MGL = 45.0         # N m, its gravity moment (13 kg at 0.35 m)
A0, A1, W = 0.1, 0.4, 2.0 * math.pi * 1.0   # program phi_j(t) = A0 + A1 sin(W t)


def _program(t):
    """Return phi, phi', phi'', phi''' of the sinusoidal program."""
    s, c = math.sin(W * t), math.cos(W * t)
    return A0 + A1 * s, A1 * W * c, -A1 * W * W * s, -A1 * W ** 3 * c


def _load(t):
    """Return the nominal servo load F_L and its rate for the inertia + gravity joint."""
    q, dq, ddq, dddq = _program(t)
    return J_LEG * ddq + MGL * math.sin(q), J_LEG * dddq + MGL * math.cos(q) * dq


def _track(params, feedforward, dt=2e-4, t_end=2.0):
    """Simulate the servo on J q'' = tau - MGL sin q; return the RMS error after 1 s."""
    q, dq = _program(0.0)[:2]
    servo = PneumaticServo(params, torque0=_load(0.0)[0])
    n = int(round(t_end / dt))
    err = []
    for k in range(n):
        t = k * dt
        u = _program(t)[0]
        if feedforward:
            F, dF = _load(t)
            K, ok = equivalent_input(F, dF, u, _program(t)[1], params)
            assert ok
            u = u + float(K)
        tau = servo.step(dt, u, q, dq)
        dq += dt * (tau - MGL * math.sin(q)) / J_LEG        # semi-implicit Euler
        q += dt * dq
        if t + dt >= 1.0:
            err.append(q - _program(t + dt)[0])
    return float(np.sqrt(np.mean(np.square(err))))


def test_defaults_are_stable_and_reasonable():
    """Check the default gains: stable by Routh's criterion with a modest margin."""
    p = ServoParams()
    assert p.kp == pytest.approx((2 * math.pi * 2.5) ** 2)
    assert p.kd == pytest.approx(2 * 0.8 * 2 * math.pi * 2.5)
    assert 2.0 < p.stability_ratio() < 5.0
    q = ServoParams.from_bandwidth(J_LEG)
    assert q.kp == pytest.approx(J_LEG * p.kp) and q.kd == pytest.approx(J_LEG * p.kd)
    with pytest.raises(ValueError, match='Routh'):
        ServoParams.from_bandwidth(1.0, bandwidth_hz=10.0)
    with pytest.raises(ValueError):
        ServoParams(kp=-1.0)


def test_lag_is_exact_for_constant_input():
    """Check that the discretised lag equals tau_cmd (1 - exp(-t / tau_a)) for any dt."""
    p = ServoParams(tau_max=1e6)
    for dt in (1e-4, 7e-3, 0.05):
        s = PneumaticServo(p)
        cmd = p.kp * 0.2 - p.kd * 0.5 + 3.0
        t = 0.0
        for _ in range(12):
            tau = s.step(dt, 0.2, 0.0, 0.5, dM=3.0)
            t += dt
            assert tau == pytest.approx(cmd * (1.0 - math.exp(-t / p.tau_a)), rel=1e-12)


def test_saturation_and_rate_limit():
    """Check the torque never leaves +-tau_max and its slew never exceeds rate_max."""
    p = ServoParams(tau_max=40.0, rate_max=500.0)
    s = PneumaticServo(p)
    dt = 1e-3
    taus = [s.step(dt, 10.0, 0.0, 0.0) for _ in range(200)]
    assert max(taus) == pytest.approx(40.0) and min(taus) >= 0.0
    assert np.max(np.diff([0.0] + taus)) <= 500.0 * dt + 1e-12
    taus = [s.step(dt, -10.0, 0.0, 0.0) for _ in range(300)]
    assert min(taus) == pytest.approx(-40.0)
    s.reset()
    assert s.torque == 0.0
    s.reset(1e3)
    assert s.torque == 40.0


def test_bank_of_servos_broadcasts():
    """Check that array parameters make a bank of independent servos."""
    p = ServoParams(kp=np.array([100.0, 200.0]), kd=np.array([10.0, 20.0]))
    s = PneumaticServo(p, torque0=np.zeros(2))
    out = s.step(0.01, np.array([0.1, 0.1]), 0.0, 0.0)
    assert out.shape == (2,) and out[1] == pytest.approx(2 * out[0])


def test_equivalent_input_inverts_the_servo_and_masks_saturation():
    """Check K = (F_L + tau_a F_L' + kd phi' - dM) / kp and the saturation mask."""
    p = ServoParams(tau_max=100.0, rate_max=1000.0)
    F = np.array([10.0, -50.0, 120.0, 20.0])
    dF = np.array([0.0, 200.0, 0.0, 2000.0])
    dphi = np.array([0.5, -1.0, 0.0, 0.0])
    K, ok = equivalent_input(F, dF, np.zeros(4), dphi, p, dM=2.0)
    np.testing.assert_allclose(K, (F + p.tau_a * dF + p.kd * dphi - 2.0) / p.kp)
    assert ok.tolist() == [True, True, False, False]
    # holding phi = 0.3 at rest, the command 0.3 + K gives F_L once the lag has settled
    K0, _ = equivalent_input(F[0], 0.0, 0.3, 0.0, p)
    s = PneumaticServo(p)
    for _ in range(2000):
        tau = s.step(1e-3, 0.3 + float(K0), 0.3, 0.0)
    assert tau == pytest.approx(F[0], rel=1e-9)


def test_feedforward_shrinks_the_tracking_error():
    """Check that K_j feedforward makes the RMS tracking error over 5x smaller (Fig. 18)."""
    p = ServoParams.from_bandwidth(J_LEG)
    e_plain = _track(p, feedforward=False)
    e_ff = _track(p, feedforward=True)
    assert e_plain > 0.02              # the modest-gain servo alone is visibly off the program
    assert e_ff < e_plain / 5.0, (e_plain, e_ff)


def test_scalar_and_vector_laws_agree():
    """One drive in plain floats (a joint_servo node's path) = the same drive in a bank."""
    p1 = ServoParams.from_bandwidth(J_LEG, 5.0, tau_max=60.0)
    bank = ServoParams(kp=np.array([p1.kp, p1.kp]), kd=np.array([p1.kd, 1.5 * p1.kd]),
                       tau_a=p1.tau_a, tau_max=np.array([60.0, 60.0]))
    one, two = PneumaticServo(p1, torque0=5.0), PneumaticServo(bank, torque0=np.array([5.0, 0]))
    rng = np.random.default_rng(1)
    for _ in range(200):
        dt, u, q, dq, dM = 0.002, *rng.normal(0.0, 0.5, 3), float(rng.normal(0.0, 20.0))
        a = one.step(dt, u, q, dq, dM)
        b = two.step(dt, np.array([u, u]), np.array([q, q]), np.array([dq, dq]),
                     np.array([dM, dM]))
        assert isinstance(a, float) and a == pytest.approx(float(b[0]), rel=1e-12, abs=1e-12)
    assert abs(a) <= 60.0


def test_the_position_channel_and_the_drive_make_the_whole_law():
    """valve_demand (the servo node's part) then drive (the drive's): step, and saturation.

    Over one interval both give the lag of ``kp (u - phi) - kd phi' + dM`` (the drive's rate
    is the instant's); the demand saturates at the limit given, floats and arrays alike.
    """
    from biped_control.blocks.servo import valve_demand
    p = ServoParams.from_bandwidth(J_LEG, 5.0, tau_max=60.0)
    whole, split = PneumaticServo(p, torque0=3.0), PneumaticServo(p, torque0=3.0)
    rng = np.random.default_rng(2)
    for _ in range(100):
        u, q, dq, dM = (float(v) for v in rng.normal(0.0, 0.2, 4))
        a = whole.step(0.002, u, q, dq, dM)
        b = split.drive(0.002, valve_demand(p.kp, u, q, dM), dq)
        assert a == pytest.approx(b, rel=1e-12, abs=1e-12)
    cmd = p.kp * 0.3 - p.kd * 0.0
    expect = cmd + (3.0 - cmd) * math.exp(-0.002 / p.tau_a)
    assert PneumaticServo(p, 3.0).drive(0.002, p.kp * 0.3, 0.0) == pytest.approx(expect)
    assert valve_demand(100.0, 1.0, 0.0, 5.0, 50.0) == 50.0
    assert valve_demand(100.0, -1.0, 0.0, 0.0, 50.0) == -50.0
    np.testing.assert_array_equal(valve_demand(np.array([100.0, 1.0]), np.array([1.0, 1.0]),
                                               np.zeros(2), 0.0, 50.0), [50.0, 1.0])


def test_the_stance_command_raises_the_feedback_gain_by_the_load_share():
    """The demand on u + stance_command is kp K + kp (1 + (g - 1) w) (phi_j - phi), by hand."""
    kp, K, phi_j, phi = 1049.0, 0.01, 0.2, 0.195
    for g, w in ((1.0, 1.0), (3.0, 0.0), (3.0, 1.0), (2.0, 0.25)):
        u = phi_j + K + float(stance_command(g, phi_j - phi, w))
        want = kp * K + kp * (1.0 + (g - 1.0) * w) * (phi_j - phi)
        assert valve_demand(kp, u, phi) == pytest.approx(want, rel=1e-12)
    assert np.allclose(stance_command(2.0, [0.01, -0.02], [1.0, 0.5]), [0.01, -0.01])


def test_load_shares():
    """Each foot's share of the six pads' total; none without ground force."""
    assert np.allclose(load_shares([100.0, 50.0, 50.0, 0.0, 0.0, 0.0]), [1.0, 0.0])
    assert np.allclose(load_shares([100.0, 0.0, 0.0, 100.0, 100.0, 100.0]), [0.25, 0.75])
    assert np.array_equal(load_shares(np.zeros(6)), [0.0, 0.0])
