//! SUNDIALS CVODE (the system's libsundials through sundials-sys) on an `OdeSystem<26>`, driven
//! the way the core's integrators are: one internal step at a time (CV_ONE_STEP, stop time at the
//! end of the grid), output times served by CVodeGetDky inside the last step, and after each step
//! the core's checks (step-size collapse, finite state, the system's `check`, `progress`). The
//! step budget counts all steps (CVODE's mxstep counts per CVode call, i.e. one in CV_ONE_STEP). Adams uses fixed-point
//! iteration (CVODE's recommendation for non-stiff problems) or Newton with the dense solver; BDF
//! uses Newton with the dense direct solver and CVODE's own difference-quotient Jacobian.

use crate::{count, Run, Task};
use avservo::integrate::bdf::fd_jacobian;
use avservo::integrate::{OdeSystem, Stats};
use nalgebra::SMatrix;
use avservo::{State, N_STATE};
use std::ffi::{c_int, c_long, c_void};
use std::ptr::null_mut;
use sundials_sys as sd;

#[derive(Debug, Clone, Copy)]
pub enum Kind {
    /// CV_ADAMS with SUNNonlinSol_FixedPoint (no Jacobian)
    AdamsFixedPoint,
    /// CV_ADAMS with Newton and SUNLinSol_Dense
    AdamsNewton,
    /// CV_BDF with Newton and SUNLinSol_Dense
    Bdf,
    /// CV_BDF as `Bdf`, the Jacobian by the core's `fd_jacobian` (CVodeSetJacFn) instead of
    /// CVODE's difference quotients, whose cvLsDenseDQJac allocates a vector (N_VCloneEmpty) per call
    BdfCoreJac,
}

struct UserData<'a, S> {
    sys: &'a S,
    n_rhs: usize,
}

/// CVRhsFn: f(t, y) into ydot; a non-finite derivative is a recoverable error (CVODE retries with
/// a smaller step and stops with CV_REPTD_RHSFUNC_ERR if that keeps failing).
unsafe extern "C" fn rhs<S: OdeSystem<N_STATE>>(t: f64, y: sd::N_Vector, ydot: sd::N_Vector, ud: *mut c_void) -> c_int {
    let ud = unsafe { &mut *(ud as *mut UserData<S>) };
    let x = State::from_column_slice(unsafe { std::slice::from_raw_parts(sd::N_VGetArrayPointer(y), N_STATE) });
    let mut dx = State::zeros();
    ud.sys.rhs(t, &x, &mut dx);
    ud.n_rhs += 1;
    unsafe { std::slice::from_raw_parts_mut(sd::N_VGetArrayPointer(ydot), N_STATE) }.copy_from_slice(dx.as_slice());
    if dx.iter().all(|v| v.is_finite()) {
        0
    } else {
        1
    }
}

/// CVLsJacFn: the core's forward-difference Jacobian at (t, y) with fy = f(t, y), into CVODE's
/// column-major dense matrix.
unsafe extern "C" fn jac<S: OdeSystem<N_STATE>>(
    t: f64,
    y: sd::N_Vector,
    fy: sd::N_Vector,
    m: sd::SUNMatrix,
    ud: *mut c_void,
    _t1: sd::N_Vector,
    _t2: sd::N_Vector,
    _t3: sd::N_Vector,
) -> c_int {
    let ud = unsafe { &mut *(ud as *mut UserData<S>) };
    let mut j = SMatrix::<f64, N_STATE, N_STATE>::zeros();
    fd_jacobian(ud.sys, t, &view(y), &view(fy), &mut j);
    ud.n_rhs += N_STATE;
    unsafe { std::slice::from_raw_parts_mut(sd::SUNDenseMatrix_Data(m), N_STATE * N_STATE) }.copy_from_slice(j.as_slice());
    0
}

fn ok(flag: c_int, what: &str) {
    assert!(flag >= 0, "CVODE {what}: flag {flag}");
}

fn view(v: sd::N_Vector) -> State {
    State::from_column_slice(unsafe { std::slice::from_raw_parts(sd::N_VGetArrayPointer(v), N_STATE) })
}

/// Runs `task`.
pub fn run<S: OdeSystem<N_STATE>>(task: &Task<S>, kind: Kind, observe: &mut dyn FnMut(usize, f64, &State), progress: &mut dyn FnMut(f64) -> bool) -> Run {
    let Task { sys, tol, max_steps, x0, t_out } = *task;
    let a0 = count::allocs();
    let mut ud = UserData { sys, n_rhs: 0 };
    let t_end = *t_out.last().unwrap();
    let mut stop = None;
    let (mut ctx, y, yout, mut mem, mat, ls, nls);
    unsafe {
        ctx = null_mut();
        ok(sd::SUNContext_Create(null_mut(), &mut ctx), "SUNContext_Create");
        y = sd::N_VNew_Serial(N_STATE as sd::sunindextype, ctx);
        yout = sd::N_VNew_Serial(N_STATE as sd::sunindextype, ctx);
        std::slice::from_raw_parts_mut(sd::N_VGetArrayPointer(y), N_STATE).copy_from_slice(x0.as_slice());
        let lmm = match kind {
            Kind::Bdf | Kind::BdfCoreJac => sd::CV_BDF,
            _ => sd::CV_ADAMS,
        };
        mem = sd::CVodeCreate(lmm, ctx);
        ok(sd::CVodeInit(mem, Some(rhs::<S>), 0.0, y), "CVodeInit");
        ok(sd::CVodeSStolerances(mem, tol, tol), "CVodeSStolerances");
        ok(sd::CVodeSetUserData(mem, &mut ud as *mut UserData<S> as *mut c_void), "CVodeSetUserData");
        ok(sd::CVodeSetMaxNumSteps(mem, max_steps as c_long), "CVodeSetMaxNumSteps");
        ok(sd::CVodeSetStopTime(mem, t_end), "CVodeSetStopTime");
        match kind {
            Kind::AdamsFixedPoint => {
                mat = null_mut();
                ls = null_mut();
                nls = sd::SUNNonlinSol_FixedPoint(y, 0, ctx);
                ok(sd::CVodeSetNonlinearSolver(mem, nls), "CVodeSetNonlinearSolver");
            }
            Kind::AdamsNewton | Kind::Bdf | Kind::BdfCoreJac => {
                nls = null_mut();
                mat = sd::SUNDenseMatrix(N_STATE as sd::sunindextype, N_STATE as sd::sunindextype, ctx);
                ls = sd::SUNLinSol_Dense(y, mat, ctx);
                ok(sd::CVodeSetLinearSolver(mem, ls, mat), "CVodeSetLinearSolver");
                if let Kind::BdfCoreJac = kind {
                    ok(sd::CVodeSetJacFn(mem, Some(jac::<S>)), "CVodeSetJacFn");
                }
            }
        }
    }
    let a1 = count::allocs();
    let mut next = task.serve_start(observe);
    let mut t = 0.0;
    let mut steps = 0usize;
    while next < t_out.len() {
        if steps >= max_steps {
            stop = Some(("max steps".into(), t));
            break;
        }
        steps += 1;
        let flag = unsafe { sd::CVode(mem, t_end, y, &mut t, sd::CV_ONE_STEP) };
        if flag < 0 {
            unsafe { sd::CVodeGetCurrentTime(mem, &mut t) };
            stop = Some((format!("CVODE flag {flag}"), t));
            break;
        }
        while next < t_out.len() && t_out[next] <= t {
            ok(unsafe { sd::CVodeGetDky(mem, t_out[next], 0, yout) }, "CVodeGetDky");
            observe(next, t_out[next], &view(yout));
            next += 1;
        }
        let mut h = 0.0;
        unsafe { sd::CVodeGetLastStep(mem, &mut h) };
        stop = task.after_step(t, h, &view(y), progress);
        if stop.is_some() {
            break;
        }
    }
    let a2 = count::allocs();
    let mut st = Stats::default();
    unsafe {
        let (mut nst, mut netf, mut ncfn, mut nje, mut nsetups): (c_long, c_long, c_long, c_long, c_long) = (0, 0, 0, 0, 0);
        ok(sd::CVodeGetNumSteps(mem, &mut nst), "CVodeGetNumSteps");
        ok(sd::CVodeGetNumErrTestFails(mem, &mut netf), "CVodeGetNumErrTestFails");
        ok(sd::CVodeGetNumNonlinSolvConvFails(mem, &mut ncfn), "CVodeGetNumNonlinSolvConvFails");
        if !ls.is_null() {
            ok(sd::CVodeGetNumJacEvals(mem, &mut nje), "CVodeGetNumJacEvals");
            ok(sd::CVodeGetNumLinSolvSetups(mem, &mut nsetups), "CVodeGetNumLinSolvSetups");
        }
        st.n_accepted = nst as usize;
        st.n_rejected = (netf + ncfn) as usize;
        st.n_jac = nje as usize;
        st.n_lu = nsetups as usize; // the dense solver factors I - gamma J at every setup
        st.n_rhs = ud.n_rhs; // every RHS call: nfe, the difference-quotient Jacobian's nfeLS, 26 per `jac`
        sd::N_VDestroy(y);
        sd::N_VDestroy(yout);
        sd::CVodeFree(&mut mem as *mut *mut c_void);
        if !ls.is_null() {
            sd::SUNLinSolFree(ls);
            sd::SUNMatDestroy(mat);
        }
        if !nls.is_null() {
            sd::SUNNonlinSolFree(nls);
        }
        sd::SUNContext_Free(&mut ctx);
    }
    Run { stats: st, stop, allocs_setup: a1 - a0, allocs_run: a2 - a1 }
}
