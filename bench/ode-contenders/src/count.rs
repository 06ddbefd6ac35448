//! Counts heap allocations of the C library (CVODE's malloc/calloc/realloc) and of Rust (the
//! System allocator calls the same malloc) in one counter: this executable defines malloc, calloc
//! and realloc, which the dynamic linker binds ahead of libc's for libsundials too, and forwards
//! them to glibc's __libc_* entry points. Counting is on only inside `count`.

use std::ffi::c_void;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

static ON: AtomicBool = AtomicBool::new(false);
static N: AtomicUsize = AtomicUsize::new(0);

extern "C" {
    fn __libc_malloc(size: usize) -> *mut c_void;
    fn __libc_calloc(n: usize, size: usize) -> *mut c_void;
    fn __libc_realloc(p: *mut c_void, size: usize) -> *mut c_void;
}

#[inline]
fn note() {
    if ON.load(Ordering::Relaxed) {
        N.fetch_add(1, Ordering::Relaxed);
    }
}

#[no_mangle]
pub unsafe extern "C" fn malloc(size: usize) -> *mut c_void {
    note();
    unsafe { __libc_malloc(size) }
}

#[no_mangle]
pub unsafe extern "C" fn calloc(n: usize, size: usize) -> *mut c_void {
    note();
    unsafe { __libc_calloc(n, size) }
}

#[no_mangle]
pub unsafe extern "C" fn realloc(p: *mut c_void, size: usize) -> *mut c_void {
    note();
    unsafe { __libc_realloc(p, size) }
}

/// Allocations so far (counted only while `counting(true)`).
pub fn allocs() -> usize {
    N.load(Ordering::SeqCst)
}

/// Turns counting on or off (the bench is single-threaded).
pub fn counting(on: bool) {
    ON.store(on, Ordering::SeqCst);
}
