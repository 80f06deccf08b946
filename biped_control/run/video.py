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

"""Pictures of a recorded walk: a video rendered by MuJoCo off-screen, the biped in the bag.

The biped is posed at each frame from the recorded base pose and joint angles (the bag's
``base_pose`` and ``joint_states``, :func:`biped_control.run.recording.read_run`).  ``walk.gif``
in the run folder sees it from its side with a camera that follows the pelvis; the OpenGL
context is EGL unless ``MUJOCO_GL`` names another backend (``osmesa``, ``glfw``), and without
one the run says so and goes on.  The bag gets the biped as visualization_msgs/MarkerArray on
``/biped_markers`` in frame ``world`` (one marker per visible geom of the model), so that
Foxglove or RViz shows the walk from the bag alone.
"""

from __future__ import annotations

import os
from pathlib import Path
import shutil

import numpy as np


def gl_context(width: int, height: int):
    """Return a current off-screen OpenGL context (MUJOCO_GL, default EGL); raise if none."""
    backend = os.environ.get('MUJOCO_GL', '').lower() or 'egl'
    if backend == 'egl':
        from mujoco.egl import GLContext
    elif backend == 'osmesa':
        from mujoco.osmesa import GLContext
    else:
        from mujoco.glfw import GLContext
    ctx = GLContext(width, height)
    ctx.make_current()
    return ctx


def render_frames(run: dict, bm, fps: float = 20.0, width: int = 320,
                  height: int = 240) -> list[np.ndarray]:
    """Return RGB frames (height x width x 3, uint8) of a run at ``fps`` of its sim time."""
    import mujoco
    n = min(len(run['t']), len(run['base']))
    if n == 0:
        return []
    picks = frame_ticks(run['t'][:n], fps)
    ctx = gl_context(width, height)
    try:
        m, d = bm.model, mujoco.MjData(bm.model)
        scene = mujoco.MjvScene(m, maxgeom=2000)
        con = mujoco.MjrContext(m, mujoco.mjtFontScale.mjFONTSCALE_100)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, con)
        cam = mujoco.MjvCamera()
        cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        cam.distance, cam.azimuth, cam.elevation = 3.2, 90.0, -12.0   # from the walker's left
        opt, pert = mujoco.MjvOption(), mujoco.MjvPerturb()
        viewport = mujoco.MjrRect(0, 0, width, height)
        rgb = np.empty((height, width, 3), dtype=np.uint8)
        base = m.jnt_bodyid[0]                                 # the pelvis (free joint)
        frames = []
        for i in picks:
            d.qpos[:7] = run['base'][i]
            bm.set_coords(d.qpos, run['q'][i])
            mujoco.mj_kinematics(m, d)
            cam.lookat[:] = [d.xpos[base][0], d.xpos[base][1], 0.8]
            mujoco.mjv_updateScene(m, d, opt, pert, cam, mujoco.mjtCatBit.mjCAT_ALL, scene)
            mujoco.mjr_render(viewport, scene, con)
            mujoco.mjr_readPixels(rgb, None, viewport, con)
            frames.append(np.flipud(rgb).copy())
        con.free()
        return frames
    finally:
        ctx.free()


def write_video(run: dict, bm, folder: Path, log=print, fps: float = 20.0) -> Path | None:
    """Write ``walk.gif`` of a run into ``folder``; return its path, None without a GL context."""
    from PIL import Image
    try:
        frames = render_frames(run, bm, fps)
    except Exception as exc:       # no EGL/OSMesa/display, or no OpenGL bindings: say so
        log(f'  no video: no OpenGL context for off-screen rendering ({exc})')
        return None
    if not frames:
        return None
    path = Path(folder) / 'walk.gif'
    images = [Image.fromarray(f) for f in frames]
    images[0].save(path, save_all=True, append_images=images[1:], loop=0,
                   duration=int(round(1000 / fps)))
    log(f'  video: {path} ({len(frames)} frames, {1 / fps:g} s of sim time each)')
    return path


#: The topic and type of the biped's picture in the bag.
MARKER_TOPIC = '/biped_markers'
MARKER_TYPE = 'visualization_msgs/msg/MarkerArray'
#: the fixed frame of the markers (and of base_pose)
FRAME = 'world'


def frame_ticks(t: np.ndarray, fps: float) -> np.ndarray:
    """Return the indices of the ticks nearest at or after every 1/fps of sim time."""
    t = np.asarray(t)
    return np.minimum(np.searchsorted(t, np.arange(t[0], t[-1] + 1e-9, 1.0 / fps)), len(t) - 1)


def marker_arrays(run: dict, bm, typestore, fps: float = 20.0) -> list[tuple[int, object]]:
    """Return [(stamp ns, MarkerArray)] of a run at ``fps``: a marker per visible biped geom.

    Boxes are cubes, spheres spheres, capsules cylinders of their full length; each marker has
    the geom's pose in ``world`` and its colour.  Messages are rosbags' (``typestore``) types.
    """
    import mujoco
    T = typestore.types
    Marker = T['visualization_msgs/msg/Marker']
    G = mujoco.mjtGeom
    BOX, SPHERE, ELLIPSOID, CAPSULE, CYLINDER = (
        int(k) for k in (G.mjGEOM_BOX, G.mjGEOM_SPHERE, G.mjGEOM_ELLIPSOID, G.mjGEOM_CAPSULE,
                         G.mjGEOM_CYLINDER))
    kinds = {BOX: Marker.CUBE, SPHERE: Marker.SPHERE, ELLIPSOID: Marker.SPHERE,
             CAPSULE: Marker.CYLINDER, CYLINDER: Marker.CYLINDER}
    m, d = bm.model, mujoco.MjData(bm.model)
    geoms = [g for g in range(m.ngeom) if int(m.geom_type[g]) in kinds and m.geom_rgba[g][3] > 0
             and m.geom_group[g] < 3]
    n = min(len(run['t']), len(run['base']))
    if n == 0:
        return []
    out, quat = [], np.zeros(4)

    def vec(cls, v):
        return T[cls](x=float(v[0]), y=float(v[1]), z=float(v[2]))

    for i in frame_ticks(run['t'][:n], fps):
        d.qpos[:7] = run['base'][i]
        bm.set_coords(d.qpos, run['q'][i])
        mujoco.mj_kinematics(m, d)
        ns = int(round(float(run['t'][i]) * 1e9))
        header = T['std_msgs/msg/Header'](
            stamp=T['builtin_interfaces/msg/Time'](sec=ns // 10**9, nanosec=ns % 10**9),
            frame_id=FRAME)
        markers = []
        for g in geoms:
            size, kind = m.geom_size[g], int(m.geom_type[g])
            if kind == SPHERE:
                scale = [2 * size[0]] * 3
            elif kind in (CAPSULE, CYLINDER):
                length = 2 * size[1] + (2 * size[0] if kind == CAPSULE else 0.0)
                scale = [2 * size[0], 2 * size[0], length]
            else:
                scale = 2 * size
            mujoco.mju_mat2Quat(quat, d.geom_xmat[g])
            r, gr, b, a = (float(c) for c in m.geom_rgba[g])
            markers.append(Marker(
                header=header, ns='biped', id=int(g), type=kinds[kind], action=Marker.ADD,
                pose=T['geometry_msgs/msg/Pose'](
                    position=vec('geometry_msgs/msg/Point', d.geom_xpos[g]),
                    orientation=T['geometry_msgs/msg/Quaternion'](
                        x=float(quat[1]), y=float(quat[2]), z=float(quat[3]), w=float(quat[0]))),
                scale=vec('geometry_msgs/msg/Vector3', scale),
                color=T['std_msgs/msg/ColorRGBA'](r=r, g=gr, b=b, a=a),
                lifetime=T['builtin_interfaces/msg/Duration'](sec=0, nanosec=0),
                frame_locked=False, points=[], colors=[], texture_resource='',
                texture=T['sensor_msgs/msg/CompressedImage'](header=header, format='',
                                                             data=np.zeros(0, np.uint8)),
                uv_coordinates=[], text='', mesh_resource='',
                mesh_file=T['visualization_msgs/msg/MeshFile'](filename='',
                                                               data=np.zeros(0, np.uint8)),
                mesh_use_embedded_materials=False))
        out.append((ns, T[MARKER_TYPE](markers=markers)))
    return out


def add_markers(bag: Path, run: dict, bm, fps: float = 20.0) -> int:
    """Rewrite ``bag`` with the biped as MarkerArray on MARKER_TOPIC; return how many arrays.

    The recorded messages are copied as they are (rosbags cannot append to a bag).
    """
    from rosbags.rosbag2 import Reader

    from .recording import BagWriter
    bag = Path(bag)
    work = bag.parent / f'.{bag.name}.markers'
    shutil.rmtree(work, ignore_errors=True)
    work.mkdir()
    with Reader(bag) as r:
        topics = {c.topic: c.msgtype for c in r.connections}
        w = BagWriter(work / bag.name, topics={**topics, MARKER_TOPIC: MARKER_TYPE})
        try:
            for conn, stamp, raw in r.messages():
                w.write(conn.topic, stamp, raw)
            arrays = marker_arrays(run, bm, w.typestore, fps)
            for ns, msg in arrays:
                w.write(MARKER_TOPIC, ns, bytes(w.typestore.serialize_cdr(msg, MARKER_TYPE)))
        finally:
            w.close()
    shutil.rmtree(bag)
    (work / bag.name).rename(bag)
    work.rmdir()
    return len(arrays)


def pictures(run: dict, bm, bag: Path, folder: Path, log=print) -> dict:
    """Add the pictures of a run: walk.gif in ``folder``, the markers in ``bag``.

    Return {'video': file name or None, 'markers': MarkerArray messages in the bag}.
    """
    video = write_video(run, bm, folder, log)
    return {'video': video.name if video else None, 'markers': add_markers(bag, run, bm)}
