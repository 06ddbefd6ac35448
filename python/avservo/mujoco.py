"""The arm of Sec. 6 in MuJoCo, and the camera (1)-(2) as rendered pixels (optional extra
``avservo[mujoco]``).

- [`mjcf()`][avservo.mujoco.mjcf] generates an MJCF model from a config: the two links with the config's masses,
  centres of mass, inertias about the centre of mass and lengths, gravity as avservo simulates it,
  two torque motors, no joint damping, friction or armature unless asked for, a flat coloured
  marker on the end effector and a fixed pinhole camera posed so that its projection of the marker
  equals ``K_p k(q) + y_c0`` (derivation in docs/api.md, "MuJoCo").
- [`MujocoArm`][avservo.mujoco.MujocoArm] is a plant for ``avservo.simulate(cfg, plant=...)``: MuJoCo integrates the arm
  between the core's events with the torque held (it computes M, C and g itself).
  [`RenderedArm`][avservo.mujoco.RenderedArm] adds ``image(t, q)``: the camera frame is rendered offscreen and the marker
  detector ([`detect_marker()`][avservo.mujoco.detect_marker]) turns it into y_c.
- [`Views`][avservo.mujoco.Views] renders the camera view and a side view, for figures and videos.

Offscreen rendering runs on the CPU: ``MUJOCO_GL=egl`` through Mesa's software renderer
(llvmpipe), or ``MUJOCO_GL=osmesa`` with Debian's ``libosmesa6``; ``scripts/setup`` installs both.
If ``MUJOCO_GL`` is unset when this module is imported before ``mujoco``, it picks ``egl`` when a
Mesa EGL library loads, else ``osmesa`` when libOSMesa loads ([`GL_BACKEND`][avservo.mujoco.GL_BACKEND] says which). An
EGL context belongs to the thread that made it: render from the thread that created the plant.
"""
# long: the one optional extra: the MJCF model, the plant, the camera geometry, the renderer and the detector
from __future__ import annotations

import ctypes
import math
import os
import sys
from dataclasses import dataclass
from typing import Any, Iterable, Optional, Sequence, TypedDict, Union


def _loads(*names: str) -> bool:
    for n in names:
        try:
            ctypes.CDLL(n)
            return True
        except OSError:
            pass
    return False


def _choose_gl() -> str:
    if _loads("libEGL.so.1") and _loads("libEGL_mesa.so.0"):
        return "egl"
    if _loads("libOSMesa.so.8", "libOSMesa.so.6", "libOSMesa.so"):
        return "osmesa"
    return "egl"


if "mujoco" not in sys.modules and not os.environ.get("MUJOCO_GL"):
    os.environ["MUJOCO_GL"] = _choose_gl()
#: The offscreen GL backend in use (the value of MUJOCO_GL when mujoco was imported).
GL_BACKEND: str = os.environ.get("MUJOCO_GL", "")

from ._extras import need as _need  # noqa: E402

_need("mujoco", "avservo.mujoco")
import mujoco as mujoco  # noqa: E402  (as: re-exported, avservo.mujoco_cmd uses it)
import numpy as np  # noqa: E402
from numpy.typing import ArrayLike, NDArray  # noqa: E402

from .api import as_config  # noqa: E402
from .config import Config  # noqa: E402

__all__ = ["GL_BACKEND", "CameraGeometry", "MujocoArm", "RenderedArm", "Views", "camera_geometry", "detect_marker",
           "mjcf", "resolved_y_c0"]

#: Marker colour (pure red, emissive: its pixels are (255, 0, 0) under any light). Every other
#: object in the scene is grey (R = G = B), which the detector relies on.
MARKER_RGB = (1.0, 0.0, 0.0)

_F64 = NDArray[np.float64]
_ConfigLike = Union[Config, dict[str, Any]]
_Vec = Union[Sequence[float], _F64]


def resolved_y_c0(cfg: _ConfigLike) -> _F64:
    """y_c0 as the core resolves it: the config's value, or y_cd(0) - K_p k(q(0)) when auto."""
    from .theory import camera_matrix

    cfg = as_config(cfg)
    if cfg.camera.y_c0 is not None:
        return np.asarray(cfg.camera.y_c0, dtype=float)
    y_c0: _F64 = np.asarray(cfg.initial.y_cd, dtype=float) - camera_matrix(cfg.camera) @ kinematics(cfg, cfg.initial.q)
    return y_c0


def kinematics(cfg: Config, q: _Vec) -> _F64:
    """End effector (46)-(47) [m]."""
    a = cfg.arm
    q1, q2 = float(q[0]), float(q[1])
    return np.array([a.l1 * math.cos(q1) + a.l2 * math.cos(q1 + q2), a.l1 * math.sin(q1) + a.l2 * math.sin(q1 + q2)])


@dataclass(frozen=True)
class CameraGeometry:
    """The pinhole camera that reproduces (1)-(2).

    The image has ``width`` x ``height`` rendered pixels; each covers ``binning`` = (b1, b2) pixels
    of the paper's sensor (``sensor_px`` = its size in paper pixels, alpha_i pixels per metre). A
    detected centroid (u, v) in rendered pixels (u to the right, v down, pixel centres at k + 1/2)
    gives y_c = (b1 u, b2 v)."""

    width: int
    height: int
    sensor_px: tuple[float, float]
    binning: tuple[float, float]
    pos: tuple[float, float, float]      # camera position in the world [m]; the arm's plane is z = 0
    x_axis: tuple[float, float, float]   # image right
    y_axis: tuple[float, float, float]   # image up
    focal_m: float                       # f [m]
    sensor_m: tuple[float, float]        # sensor size [m] = sensor_px / alpha
    y_c0: tuple[float, float]            # the offset (1) this pose realizes [px]

    def project(self, p: ArrayLike) -> _F64:
        """The pinhole projection of a point p = (x, y[, z]) [m] in paper pixels (y_c)."""
        p = np.asarray(p, dtype=float)
        p3 = np.array([p[0], p[1], p[2] if len(p) > 2 else 0.0]) - np.asarray(self.pos)
        ex, ey = np.asarray(self.x_axis), np.asarray(self.y_axis)
        ez = np.cross(ex, ey)
        depth = -float(p3 @ ez)
        fx = self.focal_m * self.sensor_px[0] / self.sensor_m[0]
        fy = self.focal_m * self.sensor_px[1] / self.sensor_m[1]
        return np.array([self.sensor_px[0] / 2 + fx * float(p3 @ ex) / depth,
                         self.sensor_px[1] / 2 - fy * float(p3 @ ey) / depth])


def camera_geometry(cfg: _ConfigLike, width: int = 320, height: int = 240,
                    sensor_px: Sequence[float] = (640.0, 480.0)) -> CameraGeometry:
    """Pose and intrinsics of the camera (1)-(2) for ``cfg`` (see docs/api.md, "MuJoCo").

    K_p = (f/Z) diag(-alpha_1, alpha_2) R(phi). A pinhole at depth d = |Z| above the plane z = 0,
    looking along -z, with image axes e_x = s (cos phi, sin phi, 0) (right) and
    e_y = s (-sin phi, cos phi, 0) (up), s = sign(-Z), maps a point p of the plane to the pixel
    u = u_0 + (f alpha_1 / d) e_x.(p - c), v = v_0 - (f alpha_2 / d) e_y.(p - c) (v down), which is
    K_p p + const for both signs of Z; the camera's position c in the plane sets const = y_c0."""
    cfg = as_config(cfg)
    cam = cfg.camera
    if not (cam.Z != 0 and cam.f > 0 and cam.alpha_1 > 0 and cam.alpha_2 > 0):
        raise ValueError("camera: need f > 0, alpha_1 > 0, alpha_2 > 0 and Z != 0 for a pinhole camera")
    width, height = int(width), int(height)
    if width < 8 or height < 8:
        raise ValueError(f"camera resolution {width}x{height}: must be at least 8x8 pixels")
    Wp, Hp = float(sensor_px[0]), float(sensor_px[1])
    s = -1.0 if cam.Z > 0 else 1.0
    c, sn = math.cos(cam.phi), math.sin(cam.phi)
    ex = np.array([s * c, s * sn, 0.0])
    ey = np.array([-s * sn, s * c, 0.0])
    d = abs(cam.Z)
    y_c0 = resolved_y_c0(cfg)
    # y_c1 = Wp/2 - (f a1/d) ex.c + [K_p p]_1, y_c2 = Hp/2 + (f a2/d) ey.c + [K_p p]_2
    exc = (Wp / 2 - y_c0[0]) * d / (cam.f * cam.alpha_1)
    eyc = (y_c0[1] - Hp / 2) * d / (cam.f * cam.alpha_2)
    cpos = exc * ex + eyc * ey
    return CameraGeometry(width=width, height=height, sensor_px=(Wp, Hp), binning=(Wp / width, Hp / height),
                          pos=(float(cpos[0]), float(cpos[1]), d),
                          x_axis=(float(ex[0]), float(ex[1]), float(ex[2])),
                          y_axis=(float(ey[0]), float(ey[1]), float(ey[2])), focal_m=float(cam.f),
                          sensor_m=(Wp / cam.alpha_1, Hp / cam.alpha_2), y_c0=(float(y_c0[0]), float(y_c0[1])))


def _f(x: float) -> str:
    return repr(float(x))


def _v(xs: Iterable[float]) -> str:
    return " ".join(_f(x) for x in xs)


# long: the MJCF document, element by element, each with its source in the config
def mjcf(cfg: _ConfigLike, *, width: int = 320, height: int = 240, sensor_px: Sequence[float] = (640.0, 480.0),
         marker_radius: float = 0.012, damping: Sequence[float] = (0.0, 0.0), frictionloss: Sequence[float] = (0.0, 0.0),
         side_view: bool = True) -> str:
    """The MJCF model of the arm of ``cfg`` (an avservo Config or dict).

    Physics: only the physical parameters go in (m_i, lc_i, I_i about the centre of mass, l_i, g);
    MuJoCo computes M, C and g itself. Joint 1 at the origin, both hinges about +z, link i along
    its body's x axis, q = 0 along the world +x axis, so the end effector is (46)-(47). Gravity is
    (g, 0, 0): the potential -g[(m1 lc1 + m2 l1) cos q1 + m2 lc2 cos(q1 + q2)] gives exactly the
    gravity torques of Sec. 6 (a4, a5), i.e. the arm moves in a vertical plane and hangs along +x
    at q = 0 (the paper says "horizontal" yet keeps g = 9.8; avservo keeps gravity, and so does
    this model). No damping, friction or armature unless given; contacts are disabled. Geometry
    (link capsules, the marker, a backdrop) is visual only: the bodies' inertials are explicit.

    Camera ``camera``: see [`camera_geometry()`][avservo.mujoco.camera_geometry]; ``side`` (if ``side_view``): an oblique view
    of the arm for videos."""
    cfg = as_config(cfg)
    a = cfg.arm
    geo = camera_geometry(cfg, width, height, sensor_px)
    r = float(marker_radius)
    # link visuals lie below the plane z = 0, the marker's top face is in it (a disc parallel to the
    # image plane projects to a disc centred on the projection of its centre)
    zl = -0.035
    hh = 1e-5
    off = max(640, int(width)), max(480, int(height))
    lo, hi = min(-1.2, geo.pos[0] - 1.0), max(1.2, geo.pos[0] + 1.0)
    lo2, hi2 = min(-1.2, geo.pos[1] - 1.0), max(1.2, geo.pos[1] + 1.0)
    bx, by = (lo + hi) / 2, (lo2 + hi2) / 2
    bsx, bsy = (hi - lo) / 2 + 1.0, (hi2 - lo2) / 2 + 1.0
    side = ""
    if side_view:
        # an oblique view of the arm's plane from the front and below, gravity (+x) pointing down the image
        tgt = np.array([0.3, 0.3, 0.0])
        zc = np.array([0.0, -0.55, 0.835])
        zc /= np.linalg.norm(zc)
        yc = np.array([-1.0, 0.0, 0.0])
        xc = np.cross(yc, zc)
        cp = tgt + 1.5 * zc
        side = (f'    <camera name="side" mode="fixed" pos="{_v(cp)}" xyaxes="{_v(xc)} {_v(yc)}" fovy="50"/>\n'
                f'    <geom name="camera_body" type="box" pos="{_v((geo.pos[0], geo.pos[1], geo.pos[2] + 0.03))}" '
                'size="0.03 0.02 0.02" rgba="0.15 0.15 0.15 1" contype="0" conaffinity="0"/>\n')
    return f"""<mujoco model="avservo_two_link">
  <compiler angle="radian" inertiafromgeom="false" autolimits="true"/>
  <option timestep="0.001" integrator="RK4" gravity="{_f(a.g)} 0 0">
    <flag contact="disable"/>
  </option>
  <visual>
    <global offwidth="{off[0]}" offheight="{off[1]}"/>
    <quality offsamples="4"/>
    <headlight ambient="0.3 0.3 0.3" diffuse="0.45 0.45 0.45" specular="0 0 0"/>
  </visual>
  <asset>
    <material name="marker" rgba="{_v(MARKER_RGB)} 1" emission="1" specular="0" shininess="0" reflectance="0"/>
    <material name="link1" rgba="0.35 0.35 0.35 1" specular="0.2" reflectance="0"/>
    <material name="link2" rgba="0.55 0.55 0.55 1" specular="0.2" reflectance="0"/>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.62 0.62 0.62" rgb2="0.72 0.72 0.72" width="256" height="256"/>
    <material name="backdrop" texture="grid" texrepeat="10 10" texuniform="true" specular="0" reflectance="0"/>
  </asset>
  <worldbody>
    <light name="key" directional="true" pos="0 0 3" dir="0 0 -1" diffuse="0.4 0.4 0.4" specular="0 0 0" castshadow="false"/>
    <geom name="backdrop" type="box" pos="{_f(bx)} {_f(by)} -0.2" size="{_f(bsx)} {_f(bsy)} 0.01" material="backdrop" contype="0" conaffinity="0"/>
    <geom name="base" type="cylinder" pos="0 0 {_f(zl - 0.02)}" size="0.05 0.02" rgba="0.2 0.2 0.2 1" contype="0" conaffinity="0"/>
    <camera name="camera" mode="fixed" pos="{_v(geo.pos)}" xyaxes="{_v(geo.x_axis)} {_v(geo.y_axis)}"
            focal="{_f(geo.focal_m)} {_f(geo.focal_m)}" sensorsize="{_v(geo.sensor_m)}" resolution="{geo.width} {geo.height}"/>
{side}    <body name="link1" pos="0 0 0">
      <joint name="q1" type="hinge" axis="0 0 1" damping="{_f(damping[0])}" frictionloss="{_f(frictionloss[0])}" armature="0"/>
      <inertial pos="{_f(a.lc1)} 0 0" mass="{_f(a.m1)}" diaginertia="{_f(a.I1)} {_f(a.I1)} {_f(a.I1)}"/>
      <geom name="link1" type="capsule" fromto="0 0 {_f(zl)} {_f(a.l1)} 0 {_f(zl)}" size="0.03" material="link1" contype="0" conaffinity="0"/>
      <body name="link2" pos="{_f(a.l1)} 0 0">
        <joint name="q2" type="hinge" axis="0 0 1" damping="{_f(damping[1])}" frictionloss="{_f(frictionloss[1])}" armature="0"/>
        <inertial pos="{_f(a.lc2)} 0 0" mass="{_f(a.m2)}" diaginertia="{_f(a.I2)} {_f(a.I2)} {_f(a.I2)}"/>
        <geom name="link2" type="capsule" fromto="0 0 {_f(zl + 0.012)} {_f(a.l2)} 0 {_f(zl + 0.012)}" size="0.022" material="link2" contype="0" conaffinity="0"/>
        <site name="end_effector" pos="{_f(a.l2)} 0 0" size="0.005"/>
        <geom name="marker" type="cylinder" pos="{_f(a.l2)} 0 {_f(-hh)}" size="{_f(r)} {_f(hh)}" material="marker" contype="0" conaffinity="0"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="tau1" joint="q1" gear="1"/>
    <motor name="tau2" joint="q2" gear="1"/>
  </actuator>
</mujoco>
"""


INTEGRATORS = {"RK4": mujoco.mjtIntegrator.mjINT_RK4, "Euler": mujoco.mjtIntegrator.mjINT_EULER,
               "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT, "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST}


class MujocoArm:
    """The arm of ``cfg`` in MuJoCo, as a plant for ``avservo.simulate(cfg, plant=...)``.

    ``advance(t1, tau, t_out)`` sets the motors to tau (held) and steps MuJoCo to each output time
    and to t1. Each piece of length D is cut into n = ceil(D / timestep) equal steps, so the plant
    lands exactly on the core's event times (60 Hz exposures are not multiples of 1 ms).
    ``integrator``: "RK4" (default; fixed-step 4th order, needed for the 1e-6 rad open-loop
    cross-check, docs/api.md) or MuJoCo's "Euler", "implicit", "implicitfast".
    """

    def __init__(self, cfg: _ConfigLike, *, timestep: float = 1e-3, integrator: str = "RK4", xml: Optional[str] = None,
                 damping: Sequence[float] = (0.0, 0.0), frictionloss: Sequence[float] = (0.0, 0.0),
                 singular_stop: bool = True, **mjcf_kw: Any) -> None:
        self.cfg = as_config(cfg)
        if not (timestep > 0 and math.isfinite(timestep)):
            raise ValueError(f"timestep = {timestep!r}: must be a finite number > 0 [s]")
        if integrator not in INTEGRATORS:
            raise ValueError(f"integrator = {integrator!r}: must be one of {', '.join(INTEGRATORS)}")
        self.xml = xml if xml is not None else mjcf(self.cfg, damping=damping, frictionloss=frictionloss, **mjcf_kw)
        self.model = mujoco.MjModel.from_xml_string(self.xml)
        self.model.opt.integrator = INTEGRATORS[integrator]
        self.data = mujoco.MjData(self.model)
        self.timestep, self.integrator = float(timestep), integrator
        self.singular_tol = float(self.cfg.solver.singular_tol) if singular_stop else 0.0
        self.reset()

    def reset(self) -> None:
        """Back to the config's initial state at t = 0."""
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[:] = self.cfg.initial.q
        self.data.qvel[:] = self.cfg.initial.qdot
        mujoco.mj_forward(self.model, self.data)
        self.t = 0.0
        self.n_steps = 0
        self.n_calls = 0
        self.stopped: Optional[tuple[float, str]] = None

    def state(self) -> list[float]:
        """The arm's state [q1, q2, qdot1, qdot2]."""
        x: list[float] = self.data.qpos.tolist() + self.data.qvel.tolist()
        return x

    _BAD = (mujoco.mjtWarning.mjWARN_BADQACC, mujoco.mjtWarning.mjWARN_BADQVEL, mujoco.mjtWarning.mjWARN_BADQPOS,
            mujoco.mjtWarning.mjWARN_BADCTRL)

    def _warnings(self) -> int:
        return sum(int(self.data.warning[w].number) for w in self._BAD)

    def _step_to(self, t: float) -> bool:
        """Steps to t; False (and ``self.stopped`` set) if the run must stop there."""
        d = self.data
        dt = t - self.t
        if dt > 0:
            n = max(1, math.ceil(dt / self.timestep - 1e-9))
            self.model.opt.timestep = dt / n
            first = self.t == 0.0
            w0 = self._warnings() if first else 0
            d.time = self.t
            mujoco.mj_step(self.model, d, n)
            self.n_steps += n
            # MuJoCo's check of bad values resets the data (time to 0, q to qpos0) and warns; the time
            # test is the cheap way to see it (the warning counters cost more than the step)
            if d.time < self.t + 0.5 * dt or (first and self._warnings() != w0):
                self.stopped = (t, "MuJoCo reported an unstable simulation (bad qacc, qvel, qpos or ctrl) and reset it")
                return False
        self.t = t
        if self.singular_tol > 0:
            s2 = abs(math.sin(d.qpos[1]))
            if s2 < self.singular_tol:
                self.stopped = (t, f"arm Jacobian near singular (|sin q2| = {s2:.3e} < solver.singular_tol, "
                                "assumption A2)")
                return False
        return True

    def advance(self, t1: float, tau: _Vec, t_out: _Vec) -> list[list[float]]:
        """Integrates to t1 with tau held; the states at the times t_out and at t1. After a stop
        (``self.stopped``: a non-finite or huge torque, MuJoCo's instability check, |sin q2| below
        ``solver.singular_tol`` as avservo's own plant does) the rows are NaN: the core then ends the
        run with a DivergenceError and keeps the partial result."""
        self.n_calls += 1
        nan = [math.nan] * 4
        n_rows = len(t_out) + 1
        if self.stopped is not None:
            return [nan] * n_rows
        t0, t1_ = float(tau[0]), float(tau[1])
        if not (abs(t0) < 1e10 and abs(t1_) < 1e10):  # MuJoCo's own limit (mjMAXVAL); NaN fails too
            self.stopped = (self.t, f"torque ({t0:.6g}, {t1_:.6g}) N m is not finite or beyond MuJoCo's 1e10 limit")
            return [nan] * n_rows
        self.data.ctrl[0] = t0
        self.data.ctrl[1] = t1_
        rows: list[list[float]] = []
        for t in list(t_out) + [t1]:
            if not self._step_to(float(t)):
                return rows + [nan] * (n_rows - len(rows))
            rows.append(self.state())
        return rows

    def site_xy(self) -> _F64:
        """MuJoCo's own end-effector position [m] at the current state (forward kinematics)."""
        mujoco.mj_kinematics(self.model, self.data)
        return np.array(self.data.site("end_effector").xpos[:2])


def detect_marker(rgb: np.ndarray, min_weight: float = 3.0) -> Optional[tuple[float, float]]:
    """Sub-pixel centroid (u, v) of the red marker in an RGB frame, in pixels: u to the right, v
    down, the image spans [0, width] x [0, height] (pixel (i, j) is centred at (j + 1/2, i + 1/2)).

    Weight per pixel: w = R - (G + B)/2 (0 for every grey object, 255 for the marker); an edge pixel
    anti-aliased between the marker and a grey background has w = 255 x its marker coverage, so the
    weighted centroid is the centroid of the covered area. None when the marker is not seen (total
    weight below ``min_weight`` pixels' worth) or touches the border (a cut marker would bias it)."""
    img = np.asarray(rgb)
    r = img[..., 0].astype(np.int16)
    w = r - ((img[..., 1].astype(np.int16) + img[..., 2]) >> 1)
    rows = np.flatnonzero(w.max(axis=1) > 0)
    if rows.size == 0:
        return None
    cols = np.flatnonzero(w[rows[0]:rows[-1] + 1].max(axis=0) > 0)
    i0, i1, j0, j1 = rows[0], rows[-1] + 1, cols[0], cols[-1] + 1
    if i0 == 0 or j0 == 0 or i1 == img.shape[0] or j1 == img.shape[1]:
        return None
    sub = np.clip(w[i0:i1, j0:j1], 0, None).astype(np.float64)
    tot = sub.sum()
    if tot < 255.0 * min_weight:
        return None
    u = float(sub.sum(axis=0) @ np.arange(j0, j1)) / tot + 0.5
    v = float(sub.sum(axis=1) @ np.arange(i0, i1)) / tot + 0.5
    return u, v


class Views:
    """Offscreen renderer of a model's ``camera`` and ``side`` views (created in the calling thread)."""

    def __init__(self, model: mujoco.MjModel, width: int, height: int) -> None:
        try:
            self.renderer = mujoco.Renderer(model, height, width)
        except Exception as e:  # noqa: BLE001 - say what to do, on one line
            raise RuntimeError(
                f"offscreen rendering failed with MUJOCO_GL={GL_BACKEND or None!r}: {' '.join(str(e).split())}; "
                "set MUJOCO_GL=egl (or osmesa) before mujoco is first imported, or import avservo.mujoco first, and "
                "run scripts/setup (it installs Mesa's EGL and libosmesa6)") from None
        self.width, self.height = width, height

    def render(self, data: mujoco.MjData, camera: str = "camera",
               out: Optional[NDArray[np.uint8]] = None) -> NDArray[np.uint8]:
        """The image of ``camera`` (``"camera"`` or ``"side"``) for ``data``, into ``out`` if given."""
        self.renderer.update_scene(data, camera=camera)
        return self.renderer.render(out=out)

    def close(self) -> None:
        """Free the renderer."""
        self.renderer.close()


class FrameLog(TypedDict):
    """[`RenderedArm.log`][avservo.mujoco.RenderedArm.log]: one entry per exposure."""

    t: list[float]
    q: list[list[float]]
    y_c: list[list[float]]  # detected [px]; NaN when not seen
    render_s: list[float]
    detect_s: list[float]


class RenderedArm(MujocoArm):
    """[`MujocoArm`][avservo.mujoco.MujocoArm] with a rendered camera: ``image(t, q)`` renders the frame at the plant's
    state, detects the marker and returns y_c [px] (None: not seen; the supervisor holds the last
    good frame). Every exposure is logged in ``self.log`` (t, q, detected y_c, render and detect
    times), so detection errors can be measured against the analytic projection afterwards."""

    def __init__(self, cfg: _ConfigLike, *, width: int = 320, height: int = 240,
                 sensor_px: Sequence[float] = (640.0, 480.0), keep_frames: bool = False, **kw: Any) -> None:
        super().__init__(cfg, width=width, height=height, sensor_px=sensor_px, **kw)
        self.geometry = camera_geometry(self.cfg, width, height, sensor_px)
        self.views = Views(self.model, width, height)
        self._buf = np.empty((height, width, 3), dtype=np.uint8)
        self.keep_frames = keep_frames
        self.log: FrameLog = {"t": [], "q": [], "y_c": [], "render_s": [], "detect_s": []}
        self.frames: list[NDArray[np.uint8]] = []

    def image(self, t: float, q: _Vec) -> Optional[list[float]]:
        """Render the camera view at time ``t`` and detect the marker: its image point [px], or None if it is not seen."""
        import time as _time

        t0 = _time.perf_counter()
        mujoco.mj_kinematics(self.model, self.data)  # xpos after mj_step is from the step's start
        img = self.views.render(self.data, "camera", out=self._buf)
        t1 = _time.perf_counter()
        uv = detect_marker(img)
        t2 = _time.perf_counter()
        b = self.geometry.binning
        y = None if uv is None else [b[0] * uv[0], b[1] * uv[1]]
        L = self.log
        L["t"].append(float(t))
        L["q"].append([float(q[0]), float(q[1])])
        L["y_c"].append(y if y is not None else [math.nan, math.nan])
        L["render_s"].append(t1 - t0)
        L["detect_s"].append(t2 - t1)
        if self.keep_frames:
            self.frames.append(img.copy())
        return y

    def close(self) -> None:
        """Free the renderer."""
        self.views.close()
