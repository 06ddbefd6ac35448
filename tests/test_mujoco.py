"""The arm in MuJoCo (avservo.mujoco) against avservo's own plant, and the rendered camera.

MuJoCo computes M, C and g itself from the generated MJCF (masses, centres of mass, inertias,
lengths, gravity), so agreement with the core is independent evidence for the core's dynamics.
Numbers are printed (pytest -s) and quoted in docs/api.md, "MuJoCo".
"""
import math
import os
import subprocess
import sys

import numpy as np
import pytest

import avservo
from avservo import mujoco as am  # sets MUJOCO_GL before mujoco is imported

import mujoco  # noqa: E402  (after avservo.mujoco)

import reference_loop as R

# the paper's reference frozen at r(0) (a setpoint task), used by the rendered loop
R0 = (300.0, 200.0 + 100.0 * math.sin(1.6))


def _sampled(duration, **over):
    sec = {"sampling": {"mode": "sampled"}, "solver": {"duration": duration, "output_dt": 0.01}}
    for k, v in over.items():
        sec.setdefault(k, {}).update(v)
    return avservo.preset("default", sec)


def _open_loop_torques(t):
    """Swings of +-100 deg on joint 1 with link 2 turning over (q2 passes 0): a wide, non-chaotic test."""
    return np.column_stack([15 * np.sin(1.7 * t) + 5 * np.sin(4.3 * t), 0.8 * np.sin(2.9 * t + 0.5) + 0.3 * np.sin(6.1 * t)])


# ---------------------------------------------------------------- model

def test_the_mjcf_carries_the_physical_parameters_and_nothing_else():
    cfg = avservo.preset("default")
    p = am.MujocoArm(cfg)
    m, a = p.model, cfg.arm
    b1, b2 = m.body("link1").id, m.body("link2").id
    assert m.body_mass[b1] == a.m1 and m.body_mass[b2] == a.m2
    assert np.allclose(m.body_ipos[b1], [a.lc1, 0, 0]) and np.allclose(m.body_ipos[b2], [a.lc2, 0, 0])
    assert m.body_inertia[b1][2] == pytest.approx(a.I1) and m.body_inertia[b2][2] == pytest.approx(a.I2)
    assert np.allclose(m.body_pos[b2], [a.l1, 0, 0])
    assert np.allclose(m.opt.gravity, [a.g, 0, 0])
    assert np.all(m.dof_damping == 0) and np.all(m.dof_frictionloss == 0) and np.all(m.dof_armature == 0)
    assert m.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONTACT
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4
    # marker and visual geoms add no mass: the bodies' inertials are explicit
    assert am.MujocoArm(cfg, damping=(0.5, 0.1)).model.dof_damping.tolist() == [0.5, 0.1]


def test_mujoco_computes_the_same_M_C_g_as_the_paper():
    """MuJoCo's joint-space inertia (CRB) and bias forces (RNE) at random states against Sec. 6."""
    cfg = avservo.preset("default")
    p = am.MujocoArm(cfg)
    m, d = p.model, p.data
    ap = R.arm_parameters(**cfg.model_dump()["arm"])
    rng = np.random.default_rng(0)
    worst = 0.0
    for _ in range(50):
        q, qd = rng.uniform(-3, 3, 2), rng.uniform(-5, 5, 2)
        d.qpos[:], d.qvel[:] = q, qd
        mujoco.mj_forward(m, d)
        M = np.zeros((2, 2))
        mujoco.mj_fullM(m, d, M)  # MuJoCo 4: (m, d, dst)
        bias = R.coriolis(q, qd, ap) @ qd + R.gravity(q, ap)
        worst = max(worst, np.abs(M - R.mass_matrix(q, ap)).max(), np.abs(d.qfrc_bias - bias).max())
    print(f"MuJoCo M and C qdot + g against Sec. 6 at 50 random states: max difference {worst:.2e}")
    assert worst < 1e-12


def test_camera_geometry_reproduces_eq_1_2_for_both_signs_of_Z():
    rng = np.random.default_rng(3)
    for cam in ({}, {"Z": 0.632}, {"phi": -0.7, "alpha_2": 60000.0}, {"y_c0": (12.0, -40.0)}):
        cfg = avservo.preset("default", {"camera": cam})
        geo = am.camera_geometry(cfg)
        K = avservo.camera_matrix(cfg.camera)
        y0 = am.resolved_y_c0(cfg)
        for _ in range(20):
            q = rng.uniform(-2, 2, 2)
            y = am.kinematics(cfg, q)
            assert np.allclose(geo.project(y), K @ y + y0, atol=1e-9), cam
        # and MuJoCo's compiled camera is the one derived
        p = am.MujocoArm(cfg)
        mujoco.mj_kinematics(p.model, p.data)
        mujoco.mj_camlight(p.model, p.data)
        c = p.data.cam("camera")
        assert np.allclose(c.xpos, geo.pos) and np.allclose(c.xmat.reshape(3, 3)[:, 0], geo.x_axis)
        assert np.allclose(c.xmat.reshape(3, 3)[:, 1], geo.y_axis)


# ---------------------------------------------------------------- dynamics cross-validation

def test_open_loop_mujoco_matches_the_core_plant_over_10_s():
    cfg = avservo.preset("default", {"solver": {"rtol": 1e-12, "atol": 1e-12}})
    tk = np.arange(0, 10 + 1e-9, 1e-3)
    tau = _open_loop_torques(tk[:-1])
    t_out = (tk[:-1] + tk[1:]) / 2  # between the knots: MuJoCo splits the held step, the core uses dense output
    ref = avservo.arm_open_loop(cfg, tk, tau, np.sort(np.r_[tk, t_out]))
    p = am.MujocoArm(cfg, singular_stop=False)  # the test passes q2 through 0; the core's open loop does not stop
    rows = [p.state()]
    for k in range(len(tk) - 1):
        rows.extend(p.advance(tk[k + 1], tau[k], [t_out[k]]))
    x = np.array(rows)
    dq = np.abs(x[:, :2] - ref[:, :2]).max()
    dqd = np.abs(x[:, 2:] - ref[:, 2:]).max()
    print(f"open loop, 10 s, MuJoCo RK4 h = 1 ms against the core (Dopri5, tol 1e-12): max |dq| = {dq:.2e} rad, "
          f"max |dqdot| = {dqd:.2e} rad/s; q1 in [{ref[:, 0].min():.2f}, {ref[:, 0].max():.2f}], "
          f"q2 in [{ref[:, 1].min():.2f}, {ref[:, 1].max():.2f}] rad")
    assert np.ptp(ref[:, 0]) > 2.0 and np.ptp(ref[:, 1]) > 6.0  # a wide motion, not a small oscillation
    assert dq <= 1e-6


def test_first_order_integrators_miss_the_open_loop_bound():
    """Why RK4: MuJoCo's Euler at the same step is far off (docs/api.md quotes both)."""
    cfg = avservo.preset("default", {"solver": {"rtol": 1e-12, "atol": 1e-12}})
    tk = np.arange(0, 2 + 1e-9, 1e-3)
    tau = _open_loop_torques(tk[:-1])
    ref = avservo.arm_open_loop(cfg, tk, tau, tk)
    p = am.MujocoArm(cfg, integrator="Euler", singular_stop=False)
    x = np.array([p.state()] + [p.advance(tk[k + 1], tau[k], [])[-1] for k in range(len(tk) - 1)])
    dq = np.abs(x[:, :2] - ref[:, :2]).max()
    print(f"open loop, 2 s, MuJoCo Euler h = 1 ms: max |dq| = {dq:.2e} rad")
    assert dq > 1e-4


def test_closed_loop_on_mujoco_matches_the_core_plant():
    cfg = _sampled(10.0)
    a = avservo.simulate(cfg)
    p = am.MujocoArm(cfg)
    b = avservo.simulate(cfg, plant=p)
    dq = np.abs(a.q - b.q).max()
    de = np.abs(a.e_c - b.e_c).max()
    dtau = np.abs(a.tau - b.tau).max()
    print(f"closed loop, preset default sampled (1 kHz, 60 Hz camera), 10 s, analytic camera: MuJoCo against the "
          f"core plant: max |dq| = {dq:.2e} rad, max |de_c| = {de:.2e} px, max |dtau| = {dtau:.2e} N m "
          f"({p.n_calls} plant calls, {p.n_steps} RK4 steps)")
    assert a.events == b.events
    assert dq < 1e-9 and de < 1e-6


def test_plant_stops_like_the_core_when_the_loop_breaks():
    """30 Hz breaks the default loop (known): both plants end the run with a DivergenceError."""
    cfg = _sampled(2.0, vision={"rate": 30.0})
    with pytest.raises(avservo.DivergenceError) as ea:
        avservo.simulate(cfg)
    p = am.MujocoArm(cfg)
    with pytest.raises(avservo.DivergenceError) as eb:
        avservo.simulate(cfg, plant=p)
    assert p.stopped is not None
    print(f"30 Hz: the core plant stops at t = {ea.value.t:.4f} s ({ea.value.reason}); MuJoCo at "
          f"t = {p.stopped[0]:.4f} s ({p.stopped[1]})")
    assert abs(p.stopped[0] - ea.value.t) < 2e-3
    assert eb.value.partial is not None and len(eb.value.partial.t) > 1


def test_plant_stops_on_a_huge_torque_or_when_mujoco_resets():
    cfg = avservo.preset("default")
    p = am.MujocoArm(cfg)
    rows = p.advance(0.001, [1e12, 0.0], [0.0005])
    assert len(rows) == 2 and all(math.isnan(v) for r in rows for v in r) and "1e10" in p.stopped[1]
    p = am.MujocoArm(cfg)
    p.advance(0.001, [0.0, 0.0], [])
    p.data.qvel[:] = [1e11, 0.0]  # beyond MuJoCo's limit: it warns and resets the data to qpos0
    seen = []
    prev = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(seen.append)  # instead of printing and writing MUJOCO_LOG.TXT into the cwd
    try:
        rows = p.advance(0.002, [0.0, 0.0], [])
    finally:
        mujoco.set_mju_user_warning(prev)
    assert seen and "unstable" in seen[0]
    assert all(math.isnan(v) for v in rows[-1]) and "unstable" in p.stopped[1]


# ---------------------------------------------------------------- rendering

@pytest.fixture(scope="module")
def rendered():
    cfg = avservo.preset("default")
    p = am.RenderedArm(cfg, width=320, height=240)
    yield cfg, p
    p.close()


def test_the_gl_backend_renders(rendered):
    cfg, p = rendered
    assert am.GL_BACKEND in ("egl", "osmesa")
    img = p.views.render(p.data)
    assert img.shape == (240, 320, 3) and img.dtype == np.uint8
    red = (img[..., 0] == 255) & (img[..., 1] == 0) & (img[..., 2] == 0)
    grey = (img[..., 0] == img[..., 1]) & (img[..., 1] == img[..., 2])
    assert 60 < red.sum() < 140 and np.all(red | grey | (img[..., 0].astype(int) - img[..., 1] > 0))
    print(f"MUJOCO_GL = {am.GL_BACKEND}: marker {red.sum()} pure-red pixels; every other pixel grey or an edge")


def test_the_other_backend_works_too():
    """scripts/setup installs Mesa's EGL and OSMesa; each backend renders the same marker position."""
    other = "osmesa" if am.GL_BACKEND == "egl" else "egl"
    code = ("import avservo, avservo.mujoco as am; p = am.RenderedArm(avservo.preset('default')); "
            "y = p.image(0.0, p.state()[:2]); p.close(); print(am.GL_BACKEND, y[0], y[1])")
    env = dict(os.environ, MUJOCO_GL=other)
    env.pop("PYOPENGL_PLATFORM", None)
    r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    name, u, v = r.stdout.split()[-3:]
    assert name == other
    cfg = avservo.preset("default")
    y_true = np.array(cfg.initial.y_cd)  # the arm starts on y_cd(0) (auto y_c0)
    print(f"MUJOCO_GL = {other}: marker at ({float(u):.3f}, {float(v):.3f}) px, true {y_true}")
    assert np.abs(np.array([float(u), float(v)]) - y_true).max() < 0.5


def test_detector_accuracy_over_many_poses(rendered):
    """Detected y_c against K_p k(q) + y_c0 at 300 poses spread over the image, 320x240.

    Bound: the marker (radius 0.012 m = 11 paper px = 5.5 rendered px) is a flat disc in the arm's
    plane, so its image is a disc centred on the projection of its centre: a perfect detector has
    no bias. Error comes only from the anti-aliasing: 4 samples per pixel give each of the ~35 edge
    pixels a coverage error of at most 1/8 of a pixel; if all of them erred the same way the
    centroid would move by at most 35 * (1/8) * 5.5 / (pi 5.5^2) = 0.25 rendered px = 0.5 paper px.
    That worst case is the bound on the max; the rms must be well below it (independent errors)."""
    cfg, p = rendered
    K = avservo.camera_matrix(cfg.camera)
    y0 = am.resolved_y_c0(cfg)
    rng = np.random.default_rng(7)
    errs, n = [], 0
    while n < 300:
        q = np.array([rng.uniform(-1.2, 0.6), rng.uniform(0.3, 2.8)])
        yt = K @ am.kinematics(cfg, q) + y0
        if not (30 < yt[0] < 610 and 30 < yt[1] < 450):  # marker fully inside the 640x480 sensor
            continue
        n += 1
        p.data.qpos[:] = q
        y = p.image(0.0, q)
        assert y is not None, q
        errs.append(np.array(y) - yt)
    e = np.array(errs)
    norm = np.linalg.norm(e, axis=1)
    print(f"detector, 300 poses, 320x240 (2x2 paper px per pixel): error mean ({e[:, 0].mean():+.4f}, "
          f"{e[:, 1].mean():+.4f}) px, std ({e[:, 0].std():.4f}, {e[:, 1].std():.4f}) px, rms |e| {np.sqrt(np.mean(norm ** 2)):.4f} px, "
          f"95th percentile {np.percentile(norm, 95):.4f} px, max |e| {norm.max():.4f} px; render "
          f"{1e3 * np.median(p.log['render_s']):.2f} ms, detect {1e3 * np.median(p.log['detect_s']):.2f} ms per frame")
    assert np.abs(e.mean(axis=0)).max() < 0.03
    assert np.sqrt(np.mean(norm ** 2)) < 0.15
    assert norm.max() < 0.5


def test_a_lost_or_cut_marker_gives_no_frame(rendered):
    cfg, p = rendered
    p.data.qpos[:] = [math.pi, 0.3]   # the end effector far outside the view
    assert p.image(0.0, p.data.qpos) is None
    img = np.full((40, 40, 3), 128, np.uint8)
    img[0:5, 10:15] = (255, 0, 0)      # touches the border
    assert am.detect_marker(img) is None
    img = np.full((40, 40, 3), 128, np.uint8)
    img[10:15, 20:26] = (255, 0, 0)
    assert am.detect_marker(img) == pytest.approx((23.0, 12.5))


def test_rendered_closed_loop_converges_and_follows_the_exact_camera_within_the_detector_noise():
    """The paper's reference frozen at r(0) (a setpoint), 60 Hz camera, 6 s; the frames come from
    rendered pixels. Against the same MuJoCo loop with the exact camera (1)-(2): the rendered loop
    converges, and it differs from the exact-camera loop by no more than the detector's error. (Its
    residual, ~0.24 px, is the controller's slow adaptation: the exact-camera and continuous loops
    have it too, 0.14 px over 50-100 s; with the default gains |e_c| does not reach the detector's
    0.05 px within 100 s, whatever the camera.)"""
    cfg = _sampled(6.0, reference={"kind": "constant", "value": R0})
    a = avservo.simulate(cfg, plant=am.MujocoArm(cfg))
    p = am.RenderedArm(cfg, width=320, height=240)
    try:
        b = avservo.simulate(cfg, plant=p)
    finally:
        p.close()
    K = avservo.camera_matrix(cfg.camera)
    y0 = am.resolved_y_c0(cfg)
    det = np.array(p.log["y_c"]) - np.array([K @ am.kinematics(cfg, q) + y0 for q in p.log["q"]])
    assert np.all(np.isfinite(det)) and b.events == []
    det_rms = float(np.sqrt(np.mean(np.sum(det ** 2, axis=1))))
    last = b.t >= 4.0
    rms = lambda e: float(np.sqrt(np.mean(np.sum(e[last] ** 2, axis=1))))  # noqa: E731
    first = float(np.sqrt(np.mean(np.sum(b.e_c[b.t < 1.0] ** 2, axis=1))))
    rb, ra, rd = rms(b.e_c), rms(a.e_c), rms(b.e_c - a.e_c)
    print(f"rendered loop (setpoint r(0), 60 Hz, 320x240), {len(det)} frames: detector error rms {det_rms:.3f} px; "
          f"rms |e_c| over [4, 6] s: rendered {rb:.3f} px, exact camera {ra:.3f} px, their difference {rd:.3f} px "
          f"(first second: {first:.2f} px)")
    assert rb < 0.05 * first                  # converged
    assert rd <= 2.0 * det_rms                # it differs from the exact-camera loop by the detector's error
    assert rb <= ra + 2.0 * det_rms           # and ends at the exact-camera loop's level plus that error


# ---------------------------------------------------------------- command

def test_cli_mujoco_render_writes_report_video_and_converges(tmp_path, capsys):
    import json

    from avservo.cli.main import main
    out = tmp_path / "mj"
    rc = main(["mujoco", "--render", "--task", "setpoint", "--duration", "6", "--out", str(out)])
    assert rc == 0, capsys.readouterr().err
    for f in ("report.md", "report.html", "metrics.json", "signals.csv", "signals.npz", "frames.csv", "model.xml",
              "config.toml", "camera.mp4", "camera_frame.png", "figures/mujoco_vs_avservo.png", "figures/tracking.png",
              "figures/detection.png"):
        assert (out / f).is_file(), f
    met = json.loads((out / "metrics.json").read_text())
    vd = met["verdict"]
    assert met["cross"]["max_abs_dq_rad"] < 1e-9 and vd["converged"] and vd["follows_exact_within_detector_noise"]
    # the residual after 6 s is the controller's slow adaptation (about 0.24 px with the exact camera too),
    # above the detector's error: the report must say so rather than claim the noise level
    assert not vd["converged_to_detector_noise"]
    assert met["video"]["frames"] == 151
    rep = (out / "report.md").read_text()
    assert "**The rendered loop converged, to " in rep and "not the detector's" in rep
    print(f"avservo mujoco --render --task setpoint --duration 6: rendered rms |e_c| "
          f"{met['rendered_vs_exact']['rms_rendered_last_px']:.3f} px over the last {met['rendered_vs_exact']['window_s']:g} s, "
          f"exact camera {met['rendered_vs_exact']['rms_exact_last_px']:.3f} px, detector rms {met['frames']['error_rms_px']:.3f} px")
    # the config written repeats the avservo-plant run with `avservo simulate`
    cfg = avservo.load_config(str(out / "config.toml"))
    assert cfg.sampling.mode == "sampled" and cfg.reference.kind == "constant"
    z = np.load(out / "signals.npz")
    assert np.array_equal(avservo.simulate(cfg).q, z["avservo_q"])


def test_cli_mujoco_without_render_and_bad_options(tmp_path, capsys):
    from avservo.cli.main import main
    out = tmp_path / "mj"
    assert main(["mujoco", "--duration", "2", "--out", str(out)]) == 0
    assert (out / "report.md").is_file() and not (out / "camera.mp4").exists()
    assert "Rendered camera" not in (out / "report.md").read_text()
    capsys.readouterr()
    assert main(["mujoco", "--duration", "2", "--out", str(out)]) == 2  # not empty, no --force
    assert "already exists" in capsys.readouterr().err
    assert main(["mujoco", "--resolution", "320by240", "--out", str(tmp_path / "x")]) == 2
    assert main(["mujoco", "--timestep", "0.5", "--out", str(tmp_path / "x")]) == 2
    assert not (tmp_path / "x").exists()


def test_rendered_frames_go_through_the_camera_latency_model():
    """The detected y_c enters the core's camera sensor like the analytic one: exposed at the camera
    rate, delivered after the latency (250 Hz, 4 ms: a rate at which the loop takes that latency)."""
    cfg = _sampled(1.0, vision={"rate": 250.0, "latency": 0.004})
    p = am.RenderedArm(cfg, width=320, height=240)
    try:
        res = avservo.simulate(cfg, plant=p)
    finally:
        p.close()
    fr = res.frames
    assert len(fr["t_exposure"]) == 251 and np.allclose(fr["t_delivery"] - fr["t_exposure"], 0.004)
    assert np.allclose(fr["t_exposure"], p.log["t"]) and np.array_equal(fr["y_c_true"], np.array(p.log["y_c"]))
    assert res.events == [] and np.isnan(res.y_c_meas[0]).all() and np.isfinite(res.y_c_meas[-1]).all()
