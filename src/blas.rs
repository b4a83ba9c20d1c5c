//! OpenBLAS's thread pool, which pushgrasp's processes inherit without calling BLAS.
//!
//! Debian's OpenCV core links LAPACK and BLAS, which resolve to OpenBLAS (pthreads build);
//! OpenBLAS starts its pool when it is loaded, and each of its threads spins in `sched_yield`
//! for about 0.1 s waiting for work before it sleeps — on a 2-core machine, one core of the
//! first tenth of a second of every process (`perf record` of `bench sim`: 19 % of the
//! samples in that thread). The face never calls BLAS; libtorch's calls in `pushgrasp-nets`
//! start the pool again when they need it (OpenBLAS checks on every threaded call).

/// Shuts OpenBLAS's idle thread pool down, if OpenBLAS is loaded (found by name at run time,
/// so a machine whose BLAS is another library is left as it is). Returns whether it was.
pub fn shut_idle_pool() -> bool {
    // SAFETY: dlsym with the process's global scope and a NUL-terminated name only looks a
    // symbol up; `blas_thread_shutdown_` is OpenBLAS's exported `int (void)` (its fork
    // handler), which asks each pool thread to exit and joins it, and is a no-op when the
    // pool is not running.
    unsafe {
        let f = libc::dlsym(libc::RTLD_DEFAULT, c"blas_thread_shutdown_".as_ptr());
        if f.is_null() {
            return false;
        }
        let shutdown: extern "C" fn() -> libc::c_int = std::mem::transmute(f);
        shutdown();
    }
    true
}
