//! PyO3 binding of the avservo core: argument conversion only, no control logic.

use avservo::config::{ArmConfig, CameraConfig, Config};
use avservo::blocks::Controller as _;
use avservo::blocks::FrameIn;
use avservo::controller_kind::{supervised, AnyController};
use avservo::sensors::Frame;
use avservo::signals::Selection;
use avservo::simulate::{SimError, Trajectory};
use avservo::supervisor::Supervised;
use avservo::{arm, projection, regressor as reg, sdu as sdu_mod, AvError, N_SIGNALS, N_STATE, SIGNAL_LAYOUT, STATE_LAYOUT};
use nalgebra::{Matrix2, Vector2};
use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray1, PyArray2, PyArrayDescrMethods, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArray, PyUntypedArrayMethods};
use pyo3::create_exception;
use pyo3::exceptions::{PyRuntimeError, PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::panic::{catch_unwind, AssertUnwindSafe};

create_exception!(avservo, ConfigError, PyValueError, "Invalid configuration or argument; the message names the field and its valid range.");

fn cfg_err(e: AvError) -> PyErr {
    ConfigError::new_err(e.to_string())
}

/// Runs `f`, turning a Rust panic into a RuntimeError so that none reaches Python.
fn guard<T>(f: impl FnOnce() -> PyResult<T>) -> PyResult<T> {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(r) => r,
        Err(p) => {
            let msg = p.downcast_ref::<&str>().map(|s| s.to_string()).or_else(|| p.downcast_ref::<String>().cloned()).unwrap_or_default();
            Err(PyRuntimeError::new_err(format!("internal error in avservo core: {msg}")))
        }
    }
}

/// Loads numpy's C API while no signal is pending: loading it later, after a Ctrl-C arrived
/// during a run, fails (and rust-numpy would panic).
fn numpy_ready(py: Python<'_>) -> PyResult<()> {
    py.check_signals()?;
    let _ = PyArray1::<f64>::zeros(py, 0, false);
    Ok(())
}

fn parse(config_json: &str) -> PyResult<Config> {
    Config::from_json(config_json).map_err(cfg_err)
}

/// The signals a run records: the names given, or every signal (None).
fn selection(signals: Option<Vec<String>>) -> PyResult<Selection> {
    signals.map_or(Ok(Selection::ALL), |names| Selection::from_names(&names).map_err(cfg_err))
}

fn mat2<'py>(py: Python<'py>, m: &Matrix2<f64>) -> Bound<'py, PyArray2<f64>> {
    Array2::from_shape_fn((2, 2), |(i, j)| m[(i, j)]).into_pyarray(py)
}

fn vec1<'py>(py: Python<'py>, v: &[f64]) -> Bound<'py, PyArray1<f64>> {
    PyArray1::from_slice(py, v)
}

fn read2x2(a: &PyReadonlyArray2<'_, f64>, field: &str) -> PyResult<Matrix2<f64>> {
    let v = a.as_array();
    if v.shape() != [2, 2] {
        return Err(cfg_err(AvError::Shape { field: field.into(), expected: "shape (2, 2)".into(), got: format!("{:?}", v.shape()) }));
    }
    Ok(Matrix2::new(v[(0, 0)], v[(0, 1)], v[(1, 0)], v[(1, 1)]))
}

fn read2(a: &PyReadonlyArray1<'_, f64>, field: &str) -> PyResult<Vector2<f64>> {
    let v = a.as_array();
    if v.len() != 2 {
        return Err(cfg_err(AvError::Shape { field: field.into(), expected: "shape (2,)".into(), got: format!("({},)", v.len()) }));
    }
    Ok(Vector2::new(v[0], v[1]))
}

/// Trajectory (complete or partial) as a dict of numpy arrays.
/// The recorded arrays are moved into numpy, not copied.
fn trajectory_dict<'py>(py: Python<'py>, tr: Trajectory) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let n = tr.t.len();
    let (sig, width) = if tr.selection.is_all() { (tr.signals.into_flattened(), N_SIGNALS) } else { (tr.picked, tr.selection.width()) };
    d.set_item("signals", Array2::from_shape_vec((n, width), sig).expect("shape").into_pyarray(py))?;
    d.set_item("recorded", tr.selection.layout().map(|(name, _)| name).collect::<Vec<_>>())?;
    let st = tr.states.into_flattened();
    d.set_item("states", Array2::from_shape_vec((n, N_STATE), st).expect("shape").into_pyarray(py))?;
    d.set_item("t", PyArray1::from_vec(py, tr.t))?;
    let s = PyDict::new(py);
    s.set_item("n_accepted", tr.stats.n_accepted)?;
    s.set_item("n_rejected", tr.stats.n_rejected)?;
    s.set_item("n_rhs", tr.stats.n_rhs)?;
    s.set_item("h_min", tr.stats.h_min)?;
    s.set_item("h_max", tr.stats.h_max)?;
    s.set_item("wall_time_s", tr.wall_time_s)?;
    d.set_item("stats", s)?;
    d.set_item("K_p", mat2(py, &tr.setup.k_p))?;
    d.set_item("y_c0", vec1(py, tr.setup.y_c0.as_slice()))?;
    d.set_item("sgn_d", vec1(py, tr.setup.sgn_d.as_slice()))?;
    d.set_item("a", vec1(py, tr.setup.a.as_slice()))?;
    d.set_item("x0", vec1(py, tr.setup.x0.as_slice()))?;
    d.set_item("ticks", tr.ticks)?;
    d.set_item("frames", frames_dict(py, &tr.frames)?)?;
    d.set_item("events", tr.events.iter().map(|e| (e.t, e.kind.as_str(), e.value)).collect::<Vec<_>>())?;
    Ok(d)
}

/// Camera exposures as columns: times [s], dropped, noise, outlier offset, true and measured y_c [px].
fn frames_dict<'py>(py: Python<'py>, fr: &[Frame]) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let n = fr.len();
    let col2 = |f: fn(&Frame) -> Vector2<f64>| Array2::from_shape_fn((n, 2), |(i, j)| f(&fr[i])[j]).into_pyarray(py);
    d.set_item("t_exposure", PyArray1::from_iter(py, fr.iter().map(|f| f.t_exposure as f64 / 1e9)))?;
    d.set_item("t_delivery", PyArray1::from_iter(py, fr.iter().map(|f| f.t_delivery as f64 / 1e9)))?;
    d.set_item("dropped", PyArray1::from_iter(py, fr.iter().map(|f| f.dropped)))?;
    d.set_item("noise", col2(|f| f.noise))?;
    d.set_item("outlier", col2(|f| f.outlier))?;
    d.set_item("y_c_true", col2(|f| f.y_c_true))?;
    d.set_item("y_c_meas", col2(|f| f.y_c_meas))?;
    Ok(d)
}

/// Result dict: the trajectory plus "error": None, or {"reason", "t"} when the run stopped early.
fn outcome<'py>(py: Python<'py>, r: Result<Trajectory, SimError>) -> PyResult<Bound<'py, PyDict>> {
    match r {
        Ok(tr) => {
            let d = trajectory_dict(py, tr)?;
            d.set_item("error", py.None())?;
            Ok(d)
        }
        Err(SimError::Config(e)) => Err(cfg_err(e)),
        Err(SimError::Internal(m)) => Err(PyRuntimeError::new_err(format!("internal error in avservo core: {m}"))),
        Err(SimError::Diverged { reason, t, partial }) => {
            let d = trajectory_dict(py, *partial)?;
            let e = PyDict::new(py);
            e.set_item("reason", reason.to_string())?;
            e.set_item("t", t)?;
            d.set_item("error", e)?;
            Ok(d)
        }
    }
}

/// The progress callback of a run: called every 0.5 % of the run, at the end, and at least every
/// CHECK_EVERY of wall time (a run that hardly advances still sees Ctrl-C); Ctrl-C (a pending
/// signal) or an exception in the callback stops the run, and the error is kept for the caller.
struct Progress {
    callback: Option<Py<PyAny>>,
    last: f64,
    calls: u32,
    checked: std::time::Instant,
    err: Option<PyErr>,
}

/// Longest wall time between two interrupt checks of a run.
const CHECK_EVERY: std::time::Duration = std::time::Duration::from_millis(100);

impl Progress {
    fn new(callback: Option<Py<PyAny>>) -> Self {
        Progress { callback, last: -1.0, calls: 0, checked: std::time::Instant::now(), err: None }
    }
    /// Time to call: 0.5 % since the last call, the end, or CHECK_EVERY since the last call (the
    /// clock is read every 64th query).
    fn due(&mut self, frac: f64) -> bool {
        self.calls = self.calls.wrapping_add(1);
        let late = self.calls % 64 == 0 && self.checked.elapsed() >= CHECK_EVERY;
        if frac - self.last < 0.005 && frac < 1.0 && !late {
            return false;
        }
        self.last = self.last.max(frac);
        self.checked = std::time::Instant::now();
        true
    }
    fn call(&mut self, py: Python<'_>, frac: f64) -> bool {
        let r = py.check_signals().and_then(|_| match &self.callback {
            Some(p) => p.call1(py, (frac.min(1.0),)).map(|_| ()),
            None => Ok(()),
        });
        match r {
            Ok(()) => true,
            Err(e) => {
                self.err = Some(e);
                false
            }
        }
    }
}

/// simulate(config_json, progress=None, signals=None) -> dict. progress(fraction) is called about
/// 200 times; signals: the names to record (None: all).
#[pyfunction]
#[pyo3(signature = (config_json, progress=None, signals=None))]
fn simulate<'py>(py: Python<'py>, config_json: &str, progress: Option<Py<PyAny>>, signals: Option<Vec<String>>) -> PyResult<Bound<'py, PyDict>> {
    guard(|| {
        let cfg = parse(config_json)?;
        let sel = selection(signals)?;
        numpy_ready(py)?;
        let mut prog = Progress::new(progress);
        let res = py.detach(|| avservo::simulate::simulate_recording(&cfg, sel, &mut |frac| !prog.due(frac) || Python::attach(|py| prog.call(py, frac))));
        if let Some(e) = prog.err {
            return Err(e);
        }
        outcome(py, res)
    })
}

/// A plant written in Python, driven by the core's hybrid loop once per event (docs/architecture.md):
/// `state() -> (4,)` [q, qdot]; `advance(t1, tau, t_out) -> (len(t_out) + 1, 4)` integrates to t1
/// with tau held and returns the states at the times t_out (inside the segment) and at t1;
/// optional `image(t, q) -> (2,) or None` (its own camera). An exception stops the run.
struct PyPlant<'py> {
    obj: Bound<'py, PyAny>,
    t: f64,
    x: [f64; 4],
    has_image: bool,
    err: Option<PyErr>,
}

impl<'py> PyPlant<'py> {
    fn new(obj: Bound<'py, PyAny>) -> PyResult<Self> {
        let x = Self::row4(&obj.call_method0("state")?, "plant.state()")?;
        let has_image = obj.hasattr("image")?;
        Ok(PyPlant { obj, t: 0.0, x, has_image, err: None })
    }

    fn row4(v: &Bound<'py, PyAny>, what: &str) -> PyResult<[f64; 4]> {
        let v: Vec<f64> = v.extract().map_err(|_| cfg_err(AvError::Shape { field: what.into(), expected: "4 numbers [q1, q2, qdot1, qdot2]".into(), got: v.repr().map(|r| r.to_string()).unwrap_or_default() }))?;
        v.try_into().map_err(|v: Vec<f64>| cfg_err(AvError::Shape { field: what.into(), expected: "4 numbers".into(), got: v.len().to_string() }))
    }

    fn fail(&mut self, e: PyErr) -> avservo::integrate::Stopped {
        let msg = e.to_string();
        self.err = Some(e);
        avservo::integrate::Stopped { reason: avservo::Divergence::Plant(msg), t: self.t, stats: Default::default() }
    }
}

impl avservo::blocks::SteppedPlant for PyPlant<'_> {
    fn q_qdot(&self) -> (Vector2<f64>, Vector2<f64>) {
        (Vector2::new(self.x[0], self.x[1]), Vector2::new(self.x[2], self.x[3]))
    }
    fn advance(
        &mut self,
        t1: f64,
        tau: &Vector2<f64>,
        t_out: &[f64],
        next_out: &mut usize,
        observe: &mut dyn FnMut(usize, f64, &Vector2<f64>, &Vector2<f64>),
        _progress: &mut dyn FnMut(f64) -> bool,
    ) -> Result<(), avservo::integrate::Stopped> {
        let py = self.obj.py();
        let times = &t_out[*next_out..];
        let r = self.obj.call_method1("advance", (t1, vec1(py, tau.as_slice()), vec1(py, times)));
        let rows: Vec<Vec<f64>> = match r.and_then(|v| v.extract()) {
            Ok(v) => v,
            Err(e) => return Err(self.fail(e)),
        };
        if rows.len() != times.len() + 1 || rows.iter().any(|r| r.len() != 4) {
            let e = cfg_err(AvError::Shape { field: "plant.advance()".into(), expected: format!("({}, 4) states", times.len() + 1), got: format!("{} rows", rows.len()) });
            return Err(self.fail(e));
        }
        for (k, (row, &t)) in rows.iter().zip(times).enumerate() {
            observe(*next_out + k, t, &Vector2::new(row[0], row[1]), &Vector2::new(row[2], row[3]));
        }
        *next_out += times.len();
        let last = &rows[times.len()];
        self.x = [last[0], last[1], last[2], last[3]];
        self.t = t1;
        if !self.x.iter().all(|v| v.is_finite()) {
            return Err(avservo::integrate::Stopped { reason: avservo::Divergence::NonFinite, t: t1, stats: Default::default() });
        }
        Ok(())
    }
    fn image(&mut self, t: f64, q: &Vector2<f64>) -> Option<Vector2<f64>> {
        if !self.has_image || self.err.is_some() {
            return None;
        }
        let py = self.obj.py();
        match self.obj.call_method1("image", (t, vec1(py, q.as_slice()))) {
            Ok(v) if v.is_none() => Some(Vector2::repeat(f64::NAN)),
            Ok(v) => match v.extract::<[f64; 2]>() {
                Ok(a) => Some(Vector2::from(a)),
                Err(e) => {
                    self.err = Some(e);
                    Some(Vector2::repeat(f64::NAN))
                }
            },
            Err(e) => {
                self.err = Some(e);
                Some(Vector2::repeat(f64::NAN))
            }
        }
    }
}

/// simulate_plant(config_json, plant, progress=None) -> dict: the sampled loop of the config on a
/// plant written in Python (see PyPlant). The GIL is held: the plant is called at every event.
#[pyfunction]
#[pyo3(signature = (config_json, plant, progress=None, signals=None))]
fn simulate_plant<'py>(py: Python<'py>, config_json: &str, plant: Bound<'py, PyAny>, progress: Option<Py<PyAny>>, signals: Option<Vec<String>>) -> PyResult<Bound<'py, PyDict>> {
    guard(|| {
        let cfg = parse(config_json)?;
        let sel = selection(signals)?;
        let mut pp = PyPlant::new(plant)?;
        let mut prog = Progress::new(progress);
        let res = avservo::simulate::simulate_with_plant_recording(&cfg, &mut pp, sel, &mut |frac| !prog.due(frac) || prog.call(py, frac));
        if let Some(e) = prog.err.or(pp.err.take()) {
            return Err(e);
        }
        outcome(py, res)
    })
}

/// arm_open_loop(config_json, t_knots, tau, t_out) -> (len(t_out), 4): the core's plant (the arm (3)
/// by Dopri5 with the config's solver tolerances) driven open loop by tau[k] held on
/// [t_knots[k], t_knots[k+1]); states [q, qdot] at t_out (within [t_knots[0], t_knots[-1]]).
#[pyfunction]
fn arm_open_loop<'py>(
    py: Python<'py>,
    config_json: &str,
    t_knots: PyReadonlyArray1<'py, f64>,
    tau: PyReadonlyArray2<'py, f64>,
    t_out: PyReadonlyArray1<'py, f64>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    guard(|| {
        let cfg = parse(config_json)?;
        let (tk, tau, to) = (t_knots.as_array(), tau.as_array(), t_out.as_array());
        if tk.len() < 2 || tau.shape() != [tk.len() - 1, 2] {
            return Err(cfg_err(AvError::Shape { field: "tau".into(), expected: format!("({}, 2) for {} knots", tk.len().saturating_sub(1), tk.len()), got: format!("{:?}", tau.shape()) }));
        }
        let grid: Vec<f64> = to.iter().copied().collect();
        let taus: Vec<Vector2<f64>> = (0..tk.len() - 1).map(|k| Vector2::new(tau[(k, 0)], tau[(k, 1)])).collect();
        let knots: Vec<f64> = tk.iter().copied().collect();
        let rows = avservo::open_loop::arm_open_loop(&cfg, &knots, &taus, &grid)
            .map_err(|e| match e {
                SimError::Config(e) => cfg_err(e),
                other => PyRuntimeError::new_err(format!("arm_open_loop: {other}")),
            })?;
        let out = Array2::from_shape_vec((grid.len(), 4), rows.into_flattened()).expect("shape");
        Ok(out.into_pyarray(py))
    })
}

/// simulate_many(config_jsons, workers=None, signals=None) -> list of dicts (input order); a bad
/// config gives {"config_error": message} in its slot; signals: the names every run records.
#[pyfunction]
#[pyo3(signature = (config_jsons, workers=None, signals=None))]
fn simulate_many<'py>(py: Python<'py>, config_jsons: Vec<String>, workers: Option<usize>, signals: Option<Vec<String>>) -> PyResult<Vec<Bound<'py, PyDict>>> {
    guard(|| {
        let sel = selection(signals)?;
        let parsed: Vec<Result<Config, AvError>> = config_jsons.iter().map(|s| Config::from_json(s)).collect();
        let good: Vec<Config> = parsed.iter().filter_map(|r| r.as_ref().ok().cloned()).collect();
        numpy_ready(py)?;
        // the batch runs on its own threads; this one checks for Ctrl-C every 20 ms meanwhile
        let stop = std::sync::atomic::AtomicBool::new(false);
        let (results, interrupt) = py.detach(|| {
            std::thread::scope(|s| {
                let batch = s.spawn(|| avservo::simulate::simulate_many_recording(&good, workers, sel, &stop));
                let mut interrupt = None;
                while !batch.is_finished() {
                    std::thread::sleep(std::time::Duration::from_millis(20));
                    if interrupt.is_none() {
                        if let Err(e) = Python::attach(|py| py.check_signals()) {
                            interrupt = Some(e);
                            stop.store(true, std::sync::atomic::Ordering::Relaxed);
                        }
                    }
                }
                (batch.join(), interrupt)
            })
        });
        if let Some(e) = interrupt {
            return Err(e);
        }
        let results = results.map_err(|_| PyRuntimeError::new_err("internal error in avservo core: the batch thread panicked"))?.map_err(cfg_err)?;
        let mut it = results.into_iter();
        let mut out = Vec::with_capacity(parsed.len());
        for p in parsed {
            match p {
                Ok(_) => match it.next().expect("one result per config") {
                    Err(SimError::Config(e)) => {
                        let d = PyDict::new(py);
                        d.set_item("config_error", e.to_string())?;
                        out.push(d);
                    }
                    Err(SimError::Internal(m)) => {
                        let d = PyDict::new(py);
                        d.set_item("internal_error", m)?;
                        out.push(d);
                    }
                    r => out.push(outcome(py, r)?),
                },
                Err(e) => {
                    let d = PyDict::new(py);
                    d.set_item("config_error", e.to_string())?;
                    out.push(d);
                }
            }
        }
        Ok(out)
    })
}

#[pyfunction]
fn preset_json(name: &str) -> PyResult<String> {
    Config::preset(name).map(|c| c.to_json()).map_err(cfg_err)
}

#[pyfunction]
fn presets() -> Vec<&'static str> {
    avservo::config::PRESETS.to_vec()
}

/// Check a config document without running it (ranges, singular start, SDU existence).
#[pyfunction]
fn validate(config_json: &str) -> PyResult<()> {
    guard(|| avservo::resolve::resolve(&parse(config_json)?).map(|_| ()).map_err(cfg_err))
}

#[pyfunction]
fn signal_layout() -> Vec<(&'static str, usize)> {
    SIGNAL_LAYOUT.to_vec()
}

#[pyfunction]
fn state_layout() -> Vec<(&'static str, usize, usize)> {
    STATE_LAYOUT.to_vec()
}

#[pyfunction]
#[allow(non_snake_case)]
fn camera_matrix<'py>(py: Python<'py>, f: f64, Z: f64, alpha_1: f64, alpha_2: f64, phi: f64) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let c = CameraConfig { f, z: Z, alpha_1, alpha_2, phi, y_c0: None };
    c.validate().map_err(cfg_err)?;
    Ok(mat2(py, &projection::camera_matrix(&c)))
}

#[pyfunction]
#[allow(non_snake_case, clippy::too_many_arguments)]
fn arm_parameters<'py>(py: Python<'py>, m1: f64, m2: f64, l1: f64, l2: f64, lc1: f64, lc2: f64, I1: f64, I2: f64, g: f64) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let c = ArmConfig { m1, m2, l1, l2, lc1, lc2, i1: I1, i2: I2, g };
    c.validate().map_err(cfg_err)?;
    Ok(vec1(py, arm::arm_parameters(&c).as_slice()))
}

/// (M, C, g, J, Jdot) at (q, qdot) for a = (a1..a5) and link lengths.
#[pyfunction]
fn arm_matrices<'py>(
    py: Python<'py>,
    a: PyReadonlyArray1<'py, f64>,
    l1: f64,
    l2: f64,
    q: PyReadonlyArray1<'py, f64>,
    qdot: PyReadonlyArray1<'py, f64>,
) -> PyResult<(Bound<'py, PyArray2<f64>>, Bound<'py, PyArray2<f64>>, Bound<'py, PyArray1<f64>>, Bound<'py, PyArray2<f64>>, Bound<'py, PyArray2<f64>>)> {
    let av = a.as_array();
    if av.len() != 5 {
        return Err(cfg_err(AvError::Shape { field: "a".into(), expected: "shape (5,)".into(), got: format!("({},)", av.len()) }));
    }
    let arm = arm::Arm { l1, l2, a: nalgebra::Vector5::from_iterator(av.iter().copied()) };
    let (q, qd) = (read2(&q, "q")?, read2(&qdot, "qdot")?);
    Ok((
        mat2(py, &arm.inertia(&q)),
        mat2(py, &arm.coriolis(&q, &qd)),
        vec1(py, arm.gravity(&q).as_slice()),
        mat2(py, &arm.jacobian(&q)),
        mat2(py, &arm.jacobian_dot(&q, &qd)),
    ))
}

#[pyfunction]
fn regressor<'py>(
    py: Python<'py>,
    q: PyReadonlyArray1<'py, f64>,
    qdot: PyReadonlyArray1<'py, f64>,
    qdot_r: PyReadonlyArray1<'py, f64>,
    qddot_r: PyReadonlyArray1<'py, f64>,
) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let y = reg::regressor(&read2(&q, "q")?, &read2(&qdot, "qdot")?, &read2(&qdot_r, "qdot_r")?, &read2(&qddot_r, "qddot_r")?);
    Ok(Array2::from_shape_fn((2, 5), |(i, j)| y[(i, j)]).into_pyarray(py))
}

/// sdu(K, rel_tol) -> (S, D, U, minors, sgn_d)
#[pyfunction]
#[pyo3(signature = (k, rel_tol=1e-12))]
#[allow(clippy::type_complexity)]
fn sdu<'py>(
    py: Python<'py>,
    k: PyReadonlyArray2<'py, f64>,
    rel_tol: f64,
) -> PyResult<(Bound<'py, PyArray2<f64>>, Bound<'py, PyArray1<f64>>, Bound<'py, PyArray2<f64>>, Bound<'py, PyArray1<f64>>, Bound<'py, PyArray1<f64>>)> {
    let f = sdu_mod::sdu(&read2x2(&k, "K")?, rel_tol).map_err(cfg_err)?;
    Ok((mat2(py, &f.s), vec1(py, f.d.as_slice()), mat2(py, &f.u), vec1(py, f.minors.as_slice()), vec1(py, f.sgn_d.as_slice())))
}

/// spr_certificate(S, lambda_c) -> (P, Q, residual, hf_margin, s_min_eig)
#[pyfunction]
fn spr_certificate<'py>(
    py: Python<'py>,
    s: PyReadonlyArray2<'py, f64>,
    lambda_c: f64,
) -> PyResult<(Bound<'py, PyArray2<f64>>, Bound<'py, PyArray2<f64>>, f64, f64, f64)> {
    let c = sdu_mod::spr_certificate(&read2x2(&s, "S")?, lambda_c).map_err(cfg_err)?;
    Ok((mat2(py, &c.p), mat2(py, &c.q), c.residual, c.hf_margin, c.s_min_eig))
}

/// theta_star(K_p, u) -> (theta_1 (3,), theta_2 (2,))
#[pyfunction]
fn theta_star<'py>(py: Python<'py>, k_p: PyReadonlyArray2<'py, f64>, u: f64) -> PyResult<(Bound<'py, PyArray1<f64>>, Bound<'py, PyArray1<f64>>)> {
    let (t1, t2) = sdu_mod::theta_star(&read2x2(&k_p, "K_p")?, u).map_err(cfg_err)?;
    Ok((vec1(py, &t1), vec1(py, &t2)))
}

/// A shape as Python prints it: (3,), (2, 1).
fn py_shape(s: &[usize]) -> String {
    let parts: Vec<String> = s.iter().map(|d| d.to_string()).collect();
    if parts.len() == 1 { format!("({},)", parts[0]) } else { format!("({})", parts.join(", ")) }
}

/// `out=` of Controller.step as a float64 array it may write: TypeError for another type or dtype,
/// ConfigError (a ValueError) for another shape, a non-contiguous, read-only or borrowed array.
fn out_array<'py>(o: Bound<'py, PyAny>) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let want = "a writeable, contiguous float64 numpy array of shape (2,)";
    let Ok(u) = o.cast::<PyUntypedArray>() else {
        let ty = o.get_type().name().map(|n| n.to_string()).unwrap_or_default();
        return Err(PyTypeError::new_err(format!("out: expected {want}, got {ty}")));
    };
    let dt = u.dtype();
    if !dt.is_equiv_to(&numpy::dtype::<f64>(o.py())) {
        return Err(PyTypeError::new_err(format!("out: expected {want}, got dtype {}", dt.str().map(|s| s.to_string()).unwrap_or_default())));
    }
    if u.shape() != [2] {
        return Err(cfg_err(AvError::Shape { field: "out".into(), expected: "shape (2,)".into(), got: py_shape(u.shape()) }));
    }
    let a = o.cast_into::<PyArray1<f64>>().map_err(|_| PyTypeError::new_err(format!("out: expected {want}")))?;
    if !a.is_contiguous() {
        return Err(cfg_err(AvError::Shape { field: "out".into(), expected: want.into(), got: "a non-contiguous view".into() }));
    }
    if let Err(e) = a.try_readwrite() {
        let why = if a.getattr("flags").and_then(|f| f.getattr("writeable")).and_then(|w| w.extract::<bool>()).unwrap_or(true) {
            format!("an array in use ({e})")
        } else {
            "a read-only array".to_string()
        };
        return Err(cfg_err(AvError::Shape { field: "out".into(), expected: want.into(), got: why }));
    }
    Ok(a)
}

/// 2 floats from a numpy float64 array (fast path) or any sequence of 2 numbers.
#[inline]
fn pair(obj: &Bound<'_, PyAny>, field: &str) -> PyResult<Vector2<f64>> {
    if let Ok(a) = obj.cast::<PyArray1<f64>>() {
        let r = a.readonly();
        if let Ok(s) = r.as_slice() {
            if s.len() == 2 {
                return Ok(Vector2::new(s[0], s[1]));
            }
            return Err(cfg_err(AvError::Shape { field: field.into(), expected: "shape (2,)".into(), got: format!("({},)", s.len()) }));
        }
    }
    // not a float64 array: refuse a complex one before extract() would cast it
    if let Ok(u) = obj.cast::<PyUntypedArray>() {
        if u.dtype().kind() == b'c' {  // numpy would drop the imaginary part with a warning
            return Err(PyTypeError::new_err(format!("{field}: expected 2 real numbers, got a complex array")));
        }
    }
    let v: Vec<f64> = obj.extract().map_err(|_| cfg_err(AvError::Shape { field: field.into(), expected: "2 numbers".into(), got: obj.repr().map(|r| r.to_string()).unwrap_or_default() }))?;
    if v.len() != 2 {
        return Err(cfg_err(AvError::Shape { field: field.into(), expected: "shape (2,)".into(), got: format!("({},)", v.len()) }));
    }
    Ok(Vector2::new(v[0], v[1]))
}

/// The controller of the config (`controller.kind`) as a robot runs it: sampled, supervised,
/// actuator limits applied. The same Rust object the hybrid loop steps.
#[pyclass(name = "Controller", subclass, module = "avservo._core")]
struct PyController {
    inner: Supervised<AnyController>,
    t_last: Option<u64>,
}

#[pymethods]
impl PyController {
    #[new]
    fn new(config_json: &str) -> PyResult<Self> {
        guard(|| Ok(PyController { inner: supervised(&parse(config_json)?).map_err(cfg_err)?, t_last: None }))
    }

    /// step(t, q, qdot, y_c=None, out=None, q_exposure=None, t_exposure=None) -> tau (2,). y_c: the
    /// frame that arrived since the previous step, or None; q_exposure, t_exposure: the encoder
    /// angles latched at its exposure and its exposure time [s] (docs/real-camera.md). t [s] strictly increasing.
    #[pyo3(signature = (t, q, qdot, y_c=None, out=None, q_exposure=None, t_exposure=None))]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        t: f64,
        q: &Bound<'py, PyAny>,
        qdot: &Bound<'py, PyAny>,
        y_c: Option<&Bound<'py, PyAny>>,
        out: Option<Bound<'py, PyAny>>,
        q_exposure: Option<&Bound<'py, PyAny>>,
        t_exposure: Option<f64>,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        // out= is checked before anything changes: a bad one leaves the controller as it was
        let out = match out {
            Some(o) if !o.is_none() => Some(out_array(o)?),
            _ => None,
        };
        let tn = avservo::supervisor::tick_ns(t, self.t_last).map_err(cfg_err)?;
        let (q, qdot) = (pair(q, "q")?, pair(qdot, "qdot")?);
        let y = match y_c {
            Some(o) if !o.is_none() => Some(pair(o, "y_c")?),
            _ => None,
        };
        let q_e = match q_exposure {
            Some(o) if !o.is_none() => pair(o, "q_exposure")?,
            _ => Vector2::repeat(f64::NAN),
        };
        let t_e = t_exposure.unwrap_or(f64::NAN);
        if t_exposure.is_some() && !(t_e.is_finite() && t_e <= t) {
            return Err(cfg_err(AvError::range("t_exposure", t_e, &format!("finite and <= t = {t} s"))));
        }
        let fr = y.map(|y_c| FrameIn { y_c, t_exposure: t_e, q_exposure: q_e });
        self.t_last = Some(tn);
        let tau = self.inner.step_frame(tn, &q, &qdot, fr.as_ref());
        match out {
            Some(o) => {
                {
                    // out_array proved it writeable, contiguous, (2,) and not borrowed: these cannot fail
                    let mut w = o.try_readwrite().map_err(|e| PyValueError::new_err(format!("out: {e}")))?;
                    let s = w.as_slice_mut().map_err(|e| PyValueError::new_err(format!("out: {e}")))?;
                    s.copy_from_slice(tau.as_slice());
                }
                Ok(o)
            }
            None => Ok(PyArray1::from_slice(py, tau.as_slice())),
        }
    }

    /// Back to the state before the first step; the event log is cleared.
    fn reset(&mut self) {
        self.inner.reset();
        self.t_last = None;
    }

    /// The paper controller's 22 states (STATE_LAYOUT after q, qdot) at the last step; NaN before
    /// the first frame. A baseline (controller.kind != "paper") has no such state: ValueError.
    fn state_vector<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<f64>>> {
        match self.inner.ctrl.paper_state() {
            Some(x) => Ok(PyArray1::from_slice(py, x.as_slice())),
            None => Err(cfg_err(AvError::range("controller.kind", self.inner.ctrl.kind().as_str(), "\"paper\" for state_vector() (a baseline has no paper state)"))),
        }
    }

    /// state_into(out): the 22 states of state_vector() written into `out` (float64, contiguous,
    /// shape (22,)), nothing allocated; returns None.
    fn state_into(&self, out: &Bound<'_, PyArray1<f64>>) -> PyResult<()> {
        let x = self.inner.ctrl.paper_state().ok_or_else(|| cfg_err(AvError::range("controller.kind", self.inner.ctrl.kind().as_str(), "\"paper\" for state_into() (a baseline has no paper state)")))?;
        let mut w = out.readwrite();
        let s = w.as_slice_mut().map_err(|_| cfg_err(AvError::Shape { field: "out".into(), expected: "a contiguous float64 array of shape (22,)".into(), got: "non-contiguous".into() }))?;
        if s.len() != x.len() {
            return Err(cfg_err(AvError::Shape { field: "out".into(), expected: format!("shape ({},)", x.len()), got: format!("({},)", s.len()) }));
        }
        s.copy_from_slice(x.as_slice());
        Ok(())
    }

    /// Supervisor events so far: (t [s], kind, value).
    #[getter]
    fn events(&self) -> Vec<(f64, &'static str, f64)> {
        self.inner.events.iter().map(|e| (e.t, e.kind.as_str(), e.value)).collect()
    }

    /// Number of supervisor events so far (polling it allocates nothing).
    #[getter]
    fn n_events(&self) -> usize {
        self.inner.events.len()
    }

    /// The events from index k on (those after the first k), as (t [s], kind, value).
    fn events_since(&self, k: usize) -> Vec<(f64, &'static str, f64)> {
        self.inner.events.iter().skip(k).map(|e| (e.t, e.kind.as_str(), e.value)).collect()
    }

    /// Controller period [s] of the config.
    #[getter]
    fn period(&self) -> f64 {
        self.inner.ctrl.period()
    }

    /// True once the supervisor has latched a safe stop.
    #[getter]
    fn safe_stopped(&self) -> bool {
        self.inner.safe_stopped()
    }

    /// True once the controller has seen its first frame.
    #[getter]
    fn started(&self) -> bool {
        self.inner.ctrl.started()
    }
}

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("ConfigError", m.py().get_type::<ConfigError>())?;
    m.add_class::<PyController>()?;
    m.add_function(wrap_pyfunction!(simulate, m)?)?;
    m.add_function(wrap_pyfunction!(simulate_many, m)?)?;
    m.add_function(wrap_pyfunction!(simulate_plant, m)?)?;
    m.add_function(wrap_pyfunction!(arm_open_loop, m)?)?;
    m.add_function(wrap_pyfunction!(preset_json, m)?)?;
    m.add_function(wrap_pyfunction!(presets, m)?)?;
    m.add_function(wrap_pyfunction!(validate, m)?)?;
    m.add_function(wrap_pyfunction!(signal_layout, m)?)?;
    m.add_function(wrap_pyfunction!(state_layout, m)?)?;
    m.add_function(wrap_pyfunction!(camera_matrix, m)?)?;
    m.add_function(wrap_pyfunction!(arm_parameters, m)?)?;
    m.add_function(wrap_pyfunction!(arm_matrices, m)?)?;
    m.add_function(wrap_pyfunction!(regressor, m)?)?;
    m.add_function(wrap_pyfunction!(sdu, m)?)?;
    m.add_function(wrap_pyfunction!(spr_certificate, m)?)?;
    m.add_function(wrap_pyfunction!(theta_star, m)?)?;
    Ok(())
}
