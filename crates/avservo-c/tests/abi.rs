//! The C entry points called as C calls them: no allocation in `avservo_step` on every supervisor
//! path (counting global allocator, as crates/avservo/tests/alloc_free.rs), clear statuses for bad
//! calls, and a fuzz of random calls that never panics across the boundary.

use avservo_c::*;
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::ffi::{c_char, CStr, CString};
use std::ptr::{null, null_mut};
use std::sync::atomic::{AtomicUsize, Ordering};

struct Counting;
static ALLOCS: AtomicUsize = AtomicUsize::new(0);
static TRACE: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);
thread_local! {
    static COUNTING: Cell<bool> = const { Cell::new(false) };
}
fn note() {
    if COUNTING.with(|c| c.get()) {
        ALLOCS.fetch_add(1, Ordering::Relaxed);
        if TRACE.load(Ordering::Relaxed) {
            COUNTING.with(|c| c.set(false));
            eprintln!("{}", std::backtrace::Backtrace::force_capture());
            COUNTING.with(|c| c.set(true));
        }
    }
}
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        note();
        unsafe { System.alloc(l) }
    }
    unsafe fn alloc_zeroed(&self, l: Layout) -> *mut u8 {
        note();
        unsafe { System.alloc_zeroed(l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
        note();
        unsafe { System.realloc(p, l, n) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        unsafe { System.dealloc(p, l) }
    }
}
#[global_allocator]
static GLOBAL: Counting = Counting;

/// Allocations by this thread inside `f`.
fn count_allocs<R>(f: impl FnOnce() -> R) -> (R, usize) {
    let before = ALLOCS.load(Ordering::SeqCst);
    COUNTING.with(|c| c.set(true));
    let r = f();
    COUNTING.with(|c| c.set(false));
    (r, ALLOCS.load(Ordering::SeqCst) - before)
}

fn create(doc: &str) -> Result<*mut AvservoController, (i32, String)> {
    let text = CString::new(doc).unwrap();
    let mut h = null_mut();
    let mut err = [0 as c_char; 512];
    let s = unsafe { avservo_create(text.as_ptr(), AVSERVO_FORMAT_AUTO, &mut h, err.as_mut_ptr(), err.len()) };
    let msg = unsafe { CStr::from_ptr(err.as_ptr()) }.to_string_lossy().into_owned();
    if s == AVSERVO_OK {
        assert!(!h.is_null() && msg.is_empty());
        Ok(h)
    } else {
        assert!(h.is_null());
        Err((s, msg))
    }
}

fn message(h: *const AvservoController) -> String {
    unsafe { CStr::from_ptr(avservo_message(h)) }.to_string_lossy().into_owned()
}

const Q: [f64; 2] = [-std::f64::consts::PI / 20.0, std::f64::consts::FRAC_PI_2];
const Y: [f64; 2] = [400.3, 355.7];

/// 20,000 ticks at 1 kHz through every supervisor path: frames every 16 ticks, lost for 5 frames
/// (held) from 2 s, non-finite encoder readings and frames, and from 15 s a dark camera (safe stop).
fn drive(h: *mut AvservoController, statuses: &mut Vec<i32>) -> [f64; 2] {
    let mut acc = [0.0; 2];
    for k in 0..20_000u64 {
        let t = k as f64 * 1e-3;
        let mut q = [Q[0] + 1e-5 * (k % 100) as f64, Q[1]];
        if k % 997 == 500 {
            q[1] = f64::NAN;
        }
        let lost = (2_000..2_080).contains(&k) || k >= 15_000;
        let y = if k % 1600 == 800 { [f64::NAN, Y[1]] } else { Y };
        let frame = if k % 16 == 0 && !lost { y.as_ptr() } else { null() };
        let te = if frame.is_null() { f64::NAN } else { t };
        let mut tau = [0.0; 2];
        let s = unsafe { avservo_step(h, t, q.as_ptr(), [0.01, -0.01].as_ptr(), frame, te, tau.as_mut_ptr()) };
        statuses.push(s);
        acc[0] += tau[0];
        acc[1] += tau[1];
    }
    acc
}

#[test]
fn step_allocates_nothing_on_any_supervisor_path_for_every_kind() {
    TRACE.store(std::env::var_os("ALLOC_TRACE").is_some(), Ordering::Relaxed);
    for kind in ["paper", "kelly", "ibvs", "broyden", "adaptive_jacobian"] {
        let h = create(&format!("[sampling]\nmode = \"sampled\"\n[controller]\nkind = \"{kind}\"\n[vision]\nrate = 62.5\n")).unwrap();
        let mut statuses = Vec::with_capacity(20_000);
        let (acc, n) = count_allocs(|| drive(h, &mut statuses));
        assert_eq!(n, 0, "{kind}: 20,000 avservo_step calls allocated {n} times");
        assert!(acc.iter().all(|v| v.is_finite()), "{kind}");
        for s in [AVSERVO_OK, AVSERVO_HELD, AVSERVO_SAFE_STOP] {
            assert!(statuses.contains(&s), "{kind}: status {s} never seen");
        }
        assert!(statuses.iter().all(|&s| s >= 0), "{kind}");
        assert_eq!(unsafe { avservo_safe_stopped(h) }, 1, "{kind}");
        let kinds: Vec<i32> = events(h).iter().map(|e| e.kind).collect();
        for k in [AVSERVO_EVENT_ENCODER_INVALID, AVSERVO_EVENT_FRAME_INVALID, AVSERVO_EVENT_FRAME_MISSING, AVSERVO_EVENT_HOLD_EXPIRED, AVSERVO_EVENT_SAFE_STOP] {
            assert!(kinds.contains(&k), "{kind}: no event {k}: {kinds:?}");
        }
        unsafe { avservo_destroy(h) };
    }
}

fn events(h: *mut AvservoController) -> Vec<AvservoEvent> {
    let n = unsafe { avservo_event_count(h) } as usize;
    let mut buf = vec![AvservoEvent { index: 0, t: 0.0, kind: 0, value: 0.0 }; n];
    let mut got = 0usize;
    assert_eq!(unsafe { avservo_events(h, 0, buf.as_mut_ptr(), n, &mut got) }, AVSERVO_OK);
    buf.truncate(got);
    buf
}

#[test]
fn the_event_log_stays_bounded_and_indexed() {
    // no frame (a safe stop), and the stop torque -K_s qdot saturating at every other tick: an
    // event a tick, far more than the log holds
    let h = create("[sampling]\nmode = \"sampled\"\n[actuator]\ntau_max = [1e-9, 1e-9]\n").unwrap();
    let (_, n) = count_allocs(|| {
        for k in 0..20_000u64 {
            let frame = null();
            let qd = if k % 2 == 0 { [0.0, 0.0] } else { [1.0, 1.0] };
            let mut tau = [0.0; 2];
            unsafe { avservo_step(h, k as f64 * 1e-3, Q.as_ptr(), qd.as_ptr(), frame, f64::NAN, tau.as_mut_ptr()) };
        }
    });
    assert_eq!(n, 0);
    let total = unsafe { avservo_event_count(h) };
    let ev = events(h);
    assert!(total > AVSERVO_EVENT_CAPACITY as u64, "{total}");
    assert!(ev.len() <= AVSERVO_EVENT_CAPACITY && ev.len() >= AVSERVO_EVENT_CAPACITY - 1024, "{}", ev.len());
    assert_eq!(ev.last().unwrap().index, total - 1);
    assert!(ev.windows(2).all(|w| w[1].index == w[0].index + 1 && w[1].t >= w[0].t));
    let mut got = 0;
    let mut two = [ev[0]; 2];
    assert_eq!(unsafe { avservo_events(h, total - 2, two.as_mut_ptr(), 2, &mut got) }, AVSERVO_OK);
    assert_eq!((got, two[1].index), (2, total - 1));
    unsafe { avservo_destroy(h) };
}

#[test]
fn bad_calls_give_a_status_and_a_message() {
    // a NULL handle
    let mut tau = [7.0; 2];
    assert_eq!(unsafe { avservo_step(null_mut(), 0.0, Q.as_ptr(), Q.as_ptr(), null(), f64::NAN, tau.as_mut_ptr()) }, AVSERVO_ERR_NULL);
    assert_eq!(message(null()), "handle is NULL");
    assert_eq!(unsafe { avservo_reset(null_mut()) }, AVSERVO_ERR_NULL);
    assert!(unsafe { avservo_period(null()) }.is_nan());
    unsafe { avservo_destroy(null_mut()) };
    // a bad config names the field
    let (s, m) = create("[camera]\nphi = 2.0\n").unwrap_err();
    assert_eq!((s, m.as_str()), (AVSERVO_ERR_CONFIG, "camera.phi = 2: must be in (-pi/2, pi/2)"));
    let (s, m) = create("{\"camera\": {\"nope\": 1}}").unwrap_err();
    assert!(s == AVSERVO_ERR_CONFIG && m.starts_with("unknown config key 'camera.nope'; valid keys here: Z, alpha_1"), "{m}");
    let (_, m) = create("[initial]\nq = [0.1, nan]\n").unwrap_err();
    assert_eq!(m, "initial.q[1] = nan: must be finite");
    let (_, m) = create("[camera\n").unwrap_err();
    assert!(m.starts_with("invalid TOML"), "{m}");
    let mut h = null_mut();
    assert_eq!(unsafe { avservo_create(null(), 0, &mut h, null_mut(), 0) }, AVSERVO_ERR_NULL);
    let c = CString::new("").unwrap();
    assert_eq!(unsafe { avservo_create(c.as_ptr(), 9, &mut h, null_mut(), 0) }, AVSERVO_ERR_ARGUMENT);
    let p = CString::new("/nonexistent/avservo.toml").unwrap();
    let mut err = [0 as c_char; 64];
    assert_eq!(unsafe { avservo_create_from_file(p.as_ptr(), &mut h, err.as_mut_ptr(), err.len()) }, AVSERVO_ERR_IO);
    assert_eq!(unsafe { CStr::from_ptr(err.as_ptr()) }.to_str().unwrap(), "config file not found: /nonexistent/avservo.toml");

    let h = create("").unwrap();
    // NULL pointers, a time that does not advance, a bad exposure time: nothing done, tau untouched
    assert_eq!(unsafe { avservo_step(h, 0.0, null(), Q.as_ptr(), null(), f64::NAN, tau.as_mut_ptr()) }, AVSERVO_ERR_NULL);
    assert_eq!(message(h), "q is NULL");
    assert_eq!(unsafe { avservo_step(h, 0.0, Q.as_ptr(), [0.0; 2].as_ptr(), Y.as_ptr(), f64::NAN, tau.as_mut_ptr()) }, AVSERVO_OK);
    assert_eq!(message(h), "");
    tau = [7.0; 2];
    assert_eq!(unsafe { avservo_step(h, 0.0, Q.as_ptr(), [0.0; 2].as_ptr(), null(), f64::NAN, tau.as_mut_ptr()) }, AVSERVO_ERR_ARGUMENT);
    assert_eq!(message(h), "t = 0: must be > the previous step's t = 0 s (to the ns)");
    assert_eq!(unsafe { avservo_step(h, f64::NAN, Q.as_ptr(), [0.0; 2].as_ptr(), null(), f64::NAN, tau.as_mut_ptr()) }, AVSERVO_ERR_ARGUMENT);
    assert!(message(h).starts_with("t = NaN: must be finite"), "{}", message(h));
    assert_eq!(unsafe { avservo_step(h, 0.001, Q.as_ptr(), [0.0; 2].as_ptr(), Y.as_ptr(), 0.002, tau.as_mut_ptr()) }, AVSERVO_ERR_ARGUMENT);
    assert_eq!(message(h), "t_exposure = 0.002: must be NaN (unknown) or finite, >= 0 and <= t");
    assert_eq!(unsafe { avservo_step(h, 0.001, Q.as_ptr(), [0.0; 2].as_ptr(), null(), 0.0, tau.as_mut_ptr()) }, AVSERVO_ERR_ARGUMENT);
    assert_eq!(message(h), "t_exposure = 0: must be NaN when y_c is NULL (no frame)");
    assert_eq!(tau, [7.0; 2]);
    // a NaN measurement: held, said so
    assert_eq!(unsafe { avservo_step(h, 0.001, [f64::NAN, 0.0].as_ptr(), [0.0; 2].as_ptr(), null(), f64::NAN, tau.as_mut_ptr()) }, AVSERVO_HELD);
    assert!(message(h).contains("non-finite encoder reading") && tau.iter().all(|v| v.is_finite()), "{}", message(h));
    assert_eq!(unsafe { avservo_step(h, 0.002, Q.as_ptr(), [0.0; 2].as_ptr(), [f64::NAN; 2].as_ptr(), 0.001, tau.as_mut_ptr()) }, AVSERVO_HELD);
    assert!(message(h).contains("frame_invalid"), "{}", message(h));
    // a short buffer
    let mut st = [0.0; AVSERVO_STATE_LEN];
    assert_eq!(unsafe { avservo_state(h, st.as_mut_ptr(), AVSERVO_STATE_LEN - 1) }, AVSERVO_ERR_BUFFER);
    assert_eq!(message(h), "buf: expected room for 22 doubles, got len = 21");
    assert_eq!(unsafe { avservo_state(h, st.as_mut_ptr(), st.len()) }, AVSERVO_OK);
    let name = |i| unsafe { CStr::from_ptr(avservo_state_name(i)) }.to_str().unwrap();
    assert_eq!((name(0), name(5), name(21)), ("a_hat[0]", "x_r[0]", "ydot_cd[1]"));
    assert!(avservo_state_name(AVSERVO_STATE_LEN).is_null());
    let iy = (0..AVSERVO_STATE_LEN).position(|i| name(i) == "y_cd[0]").unwrap();
    assert!(st[iy].is_finite());
    let mut n = 0;
    assert_eq!(unsafe { avservo_events(h, 0, null_mut(), 4, &mut n) }, AVSERVO_ERR_NULL);
    assert_eq!(message(h), "buf is NULL");
    unsafe { avservo_destroy(h) };
    // a baseline has no paper state
    let b = create("[sampling]\nmode = \"sampled\"\n[controller]\nkind = \"kelly\"\n").unwrap();
    assert_eq!(unsafe { avservo_state(b, st.as_mut_ptr(), st.len()) }, AVSERVO_ERR_UNSUPPORTED);
    assert!(message(b).starts_with("controller.kind = kelly"), "{}", message(b));
    unsafe { avservo_destroy(b) };
    assert_eq!(avservo_abi_version(), AVSERVO_ABI_VERSION);
    assert!(avservo_event_kind_name(0).is_null() && avservo_event_kind_name(11).is_null());
    assert_eq!(unsafe { CStr::from_ptr(avservo_event_kind_name(AVSERVO_EVENT_ADAPTATION_STIFF)) }.to_str().unwrap(), "adaptation_stiff");
    assert_eq!(unsafe { CStr::from_ptr(avservo_event_kind_name(AVSERVO_EVENT_SAFE_STOP)) }.to_str().unwrap(), "safe_stop");
}

/// xorshift64*: deterministic random inputs.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    fn f64(&mut self) -> f64 {
        match self.next() % 8 {
            0 => f64::NAN,
            1 => [f64::INFINITY, f64::NEG_INFINITY, 0.0, -0.0, f64::MAX, f64::MIN_POSITIVE][(self.next() % 6) as usize],
            2 => f64::from_bits(self.next()),
            _ => (self.next() as f64 / u64::MAX as f64 - 0.5) * 10f64.powi((self.next() % 8) as i32 - 2),
        }
    }
}

#[test]
fn fuzz_the_entry_points() {
    let mut r = Rng(0x9E37_79B9_7F4A_7C15);
    let kinds = ["paper", "kelly", "ibvs", "broyden", "adaptive_jacobian"];
    let mut calls = 0u64;
    let mut seen = std::collections::BTreeSet::new();
    for round in 0..25 {
        let h = create(&format!("[sampling]\nmode = \"sampled\"\n[controller]\nkind = \"{}\"\n[actuator]\ntau_max = [50.0, 20.0]\n", kinds[round % 5])).unwrap();
        let mut t = 0.0;
        for _ in 0..4_000 {
            calls += 1;
            let mut tau = [f64::NAN; 2];
            let q = [Q[0] + 0.3 * r.f64().clamp(-1.0, 1.0), r.f64()];
            let qd = [r.f64(), r.f64()];
            let y = [Y[0] + r.f64(), Y[1] + r.f64()];
            // time: mostly forward, sometimes backwards, equal, NaN or huge
            t = match r.next() % 20 {
                0 => r.f64(),
                1 => t,
                _ => t + 1e-3 * (1 + r.next() % 40) as f64,
            };
            let frame = if r.next() % 3 == 0 { y.as_ptr() } else { null() };
            let te = if r.next() % 4 == 0 { r.f64() } else { f64::NAN };
            let s = match r.next() % 50 {
                0 => unsafe { avservo_reset(h) },
                1 => {
                    let mut st = [0.0; AVSERVO_STATE_LEN];
                    unsafe { avservo_state(h, st.as_mut_ptr(), (r.next() % 30) as usize) }
                }
                2 => {
                    let mut ev = [AvservoEvent { index: 0, t: 0.0, kind: 0, value: 0.0 }; 8];
                    let mut n = 0;
                    unsafe { avservo_events(h, r.next() % 100, ev.as_mut_ptr(), (r.next() % 9) as usize, &mut n) }
                }
                3 => unsafe { avservo_step(h, t, q.as_ptr(), null(), frame, te, tau.as_mut_ptr()) },
                _ => unsafe { avservo_step(h, t, q.as_ptr(), qd.as_ptr(), frame, te, tau.as_mut_ptr()) },
            };
            assert!((AVSERVO_ERR_INTERNAL..=AVSERVO_SAFE_STOP).contains(&s) && s != AVSERVO_ERR_INTERNAL, "status {s}: {}", message(h));
            if s != AVSERVO_OK {
                assert!(!message(h).is_empty(), "status {s} without a message");
            }
            seen.insert(s);
        }
        unsafe { avservo_destroy(h) };
    }
    // random documents: a status and a message, never a crash
    for _ in 0..2_000 {
        calls += 1;
        let keys = ["camera.phi", "arm.m1", "control.lambda_", "vision.rate", "supervisor.hold_frames", "initial.q", "nope", "controller.kind"];
        let k = keys[(r.next() % keys.len() as u64) as usize];
        let (sec, key) = k.split_once('.').unwrap_or(("x", k));
        let v = match r.next() % 4 {
            0 => format!("{:e}", r.f64()),
            1 => "\"paper\"".into(),
            2 => "[1.0, 2.0, 3.0]".into(),
            _ => "true".into(),
        };
        match create(&format!("[{sec}]\n{key} = {v}\n")) {
            Ok(h) => unsafe { avservo_destroy(h) },
            Err((s, m)) => assert!(s == AVSERVO_ERR_CONFIG && !m.is_empty(), "{s} {m}"),
        }
    }
    assert!(calls >= 100_000, "{calls}");
    for s in [AVSERVO_OK, AVSERVO_HELD, AVSERVO_SAFE_STOP, AVSERVO_ERR_NULL, AVSERVO_ERR_ARGUMENT, AVSERVO_ERR_BUFFER] {
        assert!(seen.contains(&s), "status {s} never produced: {seen:?}");
    }
}
