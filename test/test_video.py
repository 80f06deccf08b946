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

"""Pictures of a run: MuJoCo renders the walk off-screen (without OpenGL: no video), markers."""

from __future__ import annotations

import numpy as np
import pytest

from biped_control.run import video
from biped_control.plant.model import BipedModel, COORDS


@pytest.fixture(scope='module')
def bm() -> BipedModel:
    """Return the biped model."""
    return BipedModel()


def standing_run(n: int = 4) -> dict:
    """Return a run of ``n`` ticks 0.05 s apart: the pelvis still, the knees bending."""
    q = np.zeros((n, len(COORDS)))
    q[:, COORDS.index('l_knee')] = np.linspace(0.0, 1.0, n)
    base = np.tile([0.0, 0.0, 0.95, 1.0, 0.0, 0.0, 0.0], (n, 1))
    return {'t': 0.05 * np.arange(n), 'q': q, 'base': base}


def test_frames_show_the_biped(bm) -> None:
    """Check one frame per 0.05 s, the biped in it, and the pose changing between frames."""
    try:
        frames = video.render_frames(standing_run(), bm, fps=20.0, width=160, height=120)
    except Exception as exc:                         # noqa: BLE001 - any missing GL backend
        pytest.skip(f'no OpenGL context here: {exc}')
    assert len(frames) == 4 and frames[0].shape == (120, 160, 3)
    assert frames[0].dtype == np.uint8 and frames[0].std() > 5.0      # not a blank image
    assert np.abs(frames[0].astype(int) - frames[-1].astype(int)).sum() > 0


def test_no_gl_context_says_so_and_goes_on(bm, tmp_path, monkeypatch) -> None:
    """Check that without an OpenGL context write_video logs why, writes nothing, returns."""
    def none(*_):
        raise RuntimeError('no EGL display')
    monkeypatch.setattr(video, 'gl_context', none)
    said = []
    assert video.write_video(standing_run(), bm, tmp_path, log=said.append) is None
    assert not list(tmp_path.iterdir())
    assert 'no video' in said[0] and 'no EGL display' in said[0]


def test_write_video_gif(bm, tmp_path) -> None:
    """Check walk.gif: one frame per 1/fps of sim time."""
    from PIL import Image
    try:
        video.gl_context(16, 16).free()
    except Exception as exc:                         # noqa: BLE001 - any missing GL backend
        pytest.skip(f'no OpenGL context here: {exc}')
    said = []
    path = video.write_video(standing_run(6), bm, tmp_path, log=said.append, fps=20.0)
    assert path == tmp_path / 'walk.gif' and 'video' in said[0]
    with Image.open(path) as im:
        assert im.n_frames == 6 and im.size == (320, 240)


def _standing_bag(path, n=5):
    """Write an n-tick bag of the standing biped (joint states, forces, base pose)."""
    from rosbags.typesys import get_typestore, Stores

    from biped_control.plant.simulation import TRANSDUCER_ORDER
    from biped_control.run.recording import BagWriter

    from test_recording import joint_state

    ts = get_typestore(Stores.ROS2_JAZZY)
    T = ts.types
    run = standing_run(n)
    w = BagWriter(path)
    for k in range(n):
        ns = 50_000_000 * k
        stamp = T['builtin_interfaces/msg/Time'](sec=0, nanosec=ns)
        w.write('joint_states', ns, joint_state(ns, COORDS, run['q'][k], [0.0] * 8, [0.0] * 8))
        w.write('foot_forces', ns, joint_state(ns, TRANSDUCER_ORDER, effort=[100.0] * 6))
        x, y, z, qw, qx, qy, qz = run['base'][k]
        pose = T['geometry_msgs/msg/PoseStamped'](
            header=T['std_msgs/msg/Header'](stamp=stamp, frame_id='world'),
            pose=T['geometry_msgs/msg/Pose'](
                position=T['geometry_msgs/msg/Point'](x=x, y=y, z=z),
                orientation=T['geometry_msgs/msg/Quaternion'](x=qx, y=qy, z=qz, w=qw)))
        w.write('base_pose', ns, bytes(ts.serialize_cdr(pose, 'geometry_msgs/msg/PoseStamped')))
    w.close()


def test_run_summary_gets_the_video(synergy_file, tmp_path) -> None:
    """Check that launch_graph's post-run summary writes walk.gif and names it."""
    from rosbags.rosbag2 import Reader

    from biped_control.run.recording import read_run
    from biped_control.run.summary import summarize

    _standing_bag(tmp_path / 'bag')
    cfg = {'synergy_file': str(synergy_file), 'gait_change': None, 'synergy_library': []}
    res = summarize(cfg, {}, tmp_path / 'bag', tmp_path)
    assert res['markers'] == 5                                 # 0.05 s apart, fps 20
    with Reader(tmp_path / 'bag') as r:
        assert {c.topic: c.msgcount for c in r.connections} == {
            '/joint_states': 5, '/foot_forces': 5, '/base_pose': 5, '/imu': 0,
            '/compensation': 0, '/transducer_feedback': 0, '/stability_margin': 0,
            video.MARKER_TOPIC: 5}
    assert read_run(tmp_path / 'bag')['q'].shape == (5, 8)   # the recorded data unchanged
    assert not list(tmp_path.glob('.bag*'))
    try:
        video.gl_context(16, 16).free()
    except Exception:                                # noqa: BLE001 - any missing GL backend
        assert res['video'] is None
        return
    assert res['video'] == 'walk.gif' and (tmp_path / 'walk.gif').is_file()


def test_markers_are_the_posed_geoms(bm) -> None:
    """Check a MarkerArray per frame in world: one marker per visible geom, at its pose."""
    import mujoco
    from rosbags.typesys import get_typestore, Stores

    ts = get_typestore(Stores.ROS2_JAZZY)
    run = standing_run(3)
    arrays = video.marker_arrays(run, bm, ts, fps=20.0)
    assert [ns for ns, _ in arrays] == [0, 50_000_000, 100_000_000]
    ns, msg = arrays[-1]
    m, d = bm.model, mujoco.MjData(bm.model)
    d.qpos[:7] = run['base'][-1]
    bm.set_coords(d.qpos, run['q'][-1])
    mujoco.mj_kinematics(m, d)
    ground = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, 'ground')
    assert {mk.id for mk in msg.markers} == set(range(m.ngeom)) - {ground}
    for mk in msg.markers:
        assert mk.header.frame_id == 'world' and mk.header.stamp.nanosec == ns
        p = mk.pose.position
        np.testing.assert_allclose([p.x, p.y, p.z], d.geom_xpos[mk.id], atol=1e-12)
        assert min(mk.scale.x, mk.scale.y, mk.scale.z) > 0 and mk.color.a == 1.0
    raw = ts.serialize_cdr(msg, video.MARKER_TYPE)
    assert len(ts.deserialize_cdr(raw, video.MARKER_TYPE).markers) == len(msg.markers)


def test_run_summary_after_a_gait_change(synergy_file, synergy09_file, tmp_path) -> None:
    """With a gait change the summary tracks the schedule and plots the base synergy's law."""
    from biped_control.run.summary import summarize
    from biped_control.synergy_file import Synergy

    _standing_bag(tmp_path / 'bag')
    cfg = {'synergy_file': str(synergy_file), 'synergy_library': [str(synergy09_file)],
           'gait_change': {'t': 0.05, 'S': 0.9, 'T': Synergy.load(synergy09_file).period}}
    res = summarize(cfg, {}, tmp_path / 'bag', tmp_path)
    assert len(res['rms_joint_error_deg']) == 8
    assert (tmp_path / 'zmp_path.png').is_file() and 'zmp_error_single_support_m' in res
