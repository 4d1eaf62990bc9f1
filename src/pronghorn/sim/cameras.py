"""Simulated RGB and thermal cameras on the robot, rendered offscreen, never inside the control tick.

Rendering needs an OpenGL context: on CPU-only machines ``MUJOCO_GL=egl`` with Debian's
``libegl1 libegl-mesa0 libgl1-mesa-dri`` (about 40-50 ms per 320 x 240 frame here), so the
cameras run in their own thread at a few Hz on their own ``MjData``: the control loop only hands
over a copy of ``qpos`` (``offer``).

The camera looks ahead of the base along its heading, from just behind and above its front (a
head camera). The thermal image is a per-geometry temperature map: each pixel takes the
temperature of the geometry it sees (MuJoCo's segmentation rendering), with Gaussian noise, shown
on a fixed colour scale; a geometry whose name contains ``hot`` is at ``hot_c``, the robot's
links at ``robot_c`` and the rest of the world at ``ambient_c``.
"""

from __future__ import annotations

import io
import os
import threading
from dataclasses import dataclass

import numpy as np

__all__ = ["Cameras", "CameraParams", "MountedCameras", "geom_temperatures", "thermal_image"]


@dataclass
class CameraParams:
    """Image size, rate and the thermal scene."""

    width: int = 320
    height: int = 240
    rate_hz: float = 3.0
    ambient_c: float = 20.0
    robot_c: float = 38.0
    hot_c: float = 85.0
    noise_c: float = 0.3
    scale_c: tuple[float, float] = (15.0, 90.0)  # colour scale of the thermal image

    def validate(self) -> None:
        """Raise ValueError on a bad size, rate or scale."""
        if not (16 <= self.width <= 1920 and 16 <= self.height <= 1080):
            raise ValueError("camera size must be within 16 x 16 and 1920 x 1080")
        if not (0.0 < self.rate_hz <= 30.0):
            raise ValueError("camera rate must be in (0, 30] Hz")
        if not self.scale_c[0] < self.scale_c[1]:
            raise ValueError("thermal colour scale must be increasing")


def thermal_image(geom_ids: np.ndarray, temperatures: np.ndarray, params: CameraParams, rng) -> tuple:
    """(RGB uint8 image, temperature map [°C]) from a segmentation image of geometry ids."""
    from matplotlib import colormaps

    ids = geom_ids.astype(int)
    temp = np.where(ids >= 0, temperatures[np.clip(ids, 0, len(temperatures) - 1)], params.ambient_c)
    temp = temp + rng.normal(0.0, params.noise_c, temp.shape)
    lo, hi = params.scale_c
    rgb = colormaps["inferno"](np.clip((temp - lo) / (hi - lo), 0.0, 1.0))[..., :3]
    return (rgb * 255).astype(np.uint8), temp


def geom_temperatures(model, base_body: int, params: CameraParams) -> np.ndarray:
    """Each geometry's temperature [°C]: ``hot`` in its name, the robot's links, the ambient."""
    root = model.body_rootid[base_body]
    robot_bodies = {base_body} | {b for b in range(model.nbody) if model.body_rootid[b] == root}
    temps = np.full(model.ngeom, params.ambient_c)
    for g in range(model.ngeom):
        if "hot" in (model.geom(g).name or ""):
            temps[g] = params.hot_c
        elif model.geom_bodyid[g] in robot_bodies:
            temps[g] = params.robot_c
    return temps


class MountedCameras:
    """The robot's own cameras, rendered from the simulator's state on demand.

    The description's ``cameras`` are MuJoCo cameras on its base: an RGB camera gives its colour
    image, a thermal camera its temperature map [°C] (segmentation rendering, each geometry at its
    temperature, with noise).

    About 30-50 ms per 640 × 480 frame on this machine's CPU (EGL, Mesa): rendered only when the
    robot program asks for frames (``SimIO.set_camera_rate``).
    """

    def __init__(self, sim, mounts, params: CameraParams | None = None, seed: int = 0) -> None:
        self.sim, self.mounts = sim, {m.name: m for m in mounts}
        self.params = params or CameraParams()
        self._rng = np.random.default_rng(seed)
        self._renderers: dict = {}
        self.temperatures = geom_temperatures(sim.model, sim.base_body, self.params)
        self.render_s = 0.0  # the last frame's rendering time [s]

    def render(self, name: str) -> np.ndarray:
        """The camera's image now (RuntimeError where no OpenGL context can be made)."""
        import time

        import mujoco

        mount = self.mounts[name]
        t0 = time.perf_counter()
        r = self._renderers.get(name)
        if r is None:
            r = self._renderers[name] = mujoco.Renderer(self.sim.model, mount.height, mount.width)
            if mount.kind == "thermal":
                r.enable_segmentation_rendering()
        r.update_scene(self.sim.data, camera=name)
        image = r.render()
        if mount.kind == "thermal":
            ids = np.where(image[..., 1] == int(mujoco.mjtObj.mjOBJ_GEOM), image[..., 0], -1).astype(int)
            temps, p = self.temperatures, self.params
            image = np.where(ids >= 0, temps[np.clip(ids, 0, len(temps) - 1)], p.ambient_c)
            image = (image + self._rng.normal(0.0, p.noise_c, image.shape)).astype(np.float32)
        else:
            image = image.copy()
        self.render_s = time.perf_counter() - t0
        return image

    def close(self) -> None:
        """Free the renderers' GL contexts."""
        for r in self._renderers.values():
            r.close()
        self._renderers.clear()


def _png(image: np.ndarray) -> bytes:
    from matplotlib.image import imsave

    buf = io.BytesIO()
    imsave(buf, image, format="png")
    return buf.getvalue()


class Cameras:
    """RGB and thermal frames of a simulated robot, rendered in a background thread.

    Args:
        sim: The ``Simulator`` (its model; the thread renders on its own data).
        params: Camera parameters.
        publish: Called from the thread with (rgb_png, thermal_png, thermal_max_c) per frame.
        seed: Seed of the thermal noise.
    """

    def __init__(self, sim, params: CameraParams | None = None, publish=None, seed: int = 0) -> None:
        import mujoco

        os.environ.setdefault("MUJOCO_GL", "egl")
        self.params = params or CameraParams()
        self.params.validate()
        self.sim = sim
        self.model = sim.model
        self.data = mujoco.MjData(self.model)
        self.publish = publish
        self._rng = np.random.default_rng(seed)
        self._base = sim.base_body
        self.temperatures = geom_temperatures(self.model, self._base, self.params)
        self._qpos: np.ndarray | None = None
        self._cond = threading.Condition()
        self._stop = False
        self._thread: threading.Thread | None = None
        self.frames = 0
        self.last_render_s = 0.0
        self.thermal_max_c = float("nan")
        self.latest: tuple[bytes, bytes] | None = None

    def offer(self, qpos: np.ndarray) -> None:
        """Hand over the latest simulator ``qpos`` (cheap; the thread renders at its own rate)."""
        with self._cond:
            self._qpos = np.array(qpos, copy=True)
            self._cond.notify()

    def offer_now(self) -> None:
        """Hand over the simulator's state now (the plant's side: the cameras see the true scene)."""
        self.offer(self.sim.data.qpos)

    def render(self, qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(RGB image, thermal RGB image, temperature map) at ``qpos`` (the calling thread's GL context)."""
        import mujoco

        if not hasattr(self, "_renderer"):
            self._renderer = mujoco.Renderer(self.model, self.params.height, self.params.width)
            self._camera = mujoco.MjvCamera()
            self._camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        self.data.qpos[:] = qpos
        mujoco.mj_kinematics(self.model, self.data)
        p = self.data.xpos[self._base]
        R = self.data.xmat[self._base].reshape(3, 3)
        yaw = float(np.arctan2(R[1, 0], R[0, 0]))
        cam = self._camera
        # from 0.5 m ahead of the base origin (in front of the torso), 0.1 m above it, down 12°
        cam.lookat[:] = p + np.array([np.cos(yaw), np.sin(yaw), 0.0]) * 2.0 + np.array([0.0, 0.0, -0.21])
        cam.distance, cam.azimuth, cam.elevation = 1.5, np.degrees(yaw), -12.0
        r = self._renderer
        r.disable_segmentation_rendering()
        r.update_scene(self.data, camera=cam)
        rgb = r.render().copy()
        r.enable_segmentation_rendering()
        r.update_scene(self.data, camera=cam)
        seg = r.render()
        ids = np.where(seg[..., 1] == int(mujoco.mjtObj.mjOBJ_GEOM), seg[..., 0], -1)
        thermal, temp = thermal_image(ids, self.temperatures, self.params, self._rng)
        return rgb, thermal, temp

    def start(self) -> None:
        """Render in a background thread at ``params.rate_hz``."""
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Stop the thread (and free its GL context)."""
        with self._cond:
            self._stop = True
            self._cond.notify()
        if self._thread is not None:
            self._thread.join(timeout=2.0)

    def _run(self) -> None:
        import time

        period = 1.0 / self.params.rate_hz
        while True:
            with self._cond:
                self._cond.wait_for(lambda: self._stop or self._qpos is not None)
                if self._stop:
                    break
                qpos, self._qpos = self._qpos, None
            t0 = time.perf_counter()
            rgb, thermal, temp = self.render(qpos)
            frame = (_png(rgb), _png(thermal))
            self.last_render_s = time.perf_counter() - t0
            self.thermal_max_c = float(temp.max())
            self.latest = frame
            self.frames += 1
            if self.publish is not None:
                self.publish(frame[0], frame[1], self.thermal_max_c)
            time.sleep(max(0.0, period - self.last_render_s))
        if hasattr(self, "_renderer"):
            self._renderer.close()
