//! OpenBLAS, which pushgrasp's processes load without choosing it, kept to the caller's thread.
//!
//! Debian's OpenCV core links LAPACK and BLAS, which resolve to OpenBLAS (pthreads build), and
//! libtorch's matrix products call it. OpenBLAS starts a pool of its own threads when it is
//! loaded and wakes it for every large product; each pool thread then spins in `sched_yield`
//! for about 0.1 s before it sleeps. On a 2-core machine that is one core of the first tenth
//! of a second of every process (`perf record` of `bench sim`: 19 % of the samples in that
//! thread), and, in `pushgrasp-nets`, a pool competing with libtorch's own `threads` OpenMP
//! threads after every product. libtorch parallelises within its operations; OpenBLAS runs
//! on the thread that calls it.

/// Sets OpenBLAS to one thread and shuts its idle pool down, if OpenBLAS is loaded (found by
/// name at run time, so a machine whose BLAS is another library is left as it is). Returns
/// whether it was.
pub fn single_threaded() -> bool {
    // SAFETY: dlsym with the process's global scope and NUL-terminated names only looks
    // symbols up. `openblas_set_num_threads` is OpenBLAS's exported `void (int)`;
    // `blas_thread_shutdown_` its exported `int (void)` (its fork handler), which asks each
    // pool thread to exit and joins it, and does nothing when no pool runs.
    unsafe {
        let set = libc::dlsym(libc::RTLD_DEFAULT, c"openblas_set_num_threads".as_ptr());
        let shutdown = libc::dlsym(libc::RTLD_DEFAULT, c"blas_thread_shutdown_".as_ptr());
        if set.is_null() || shutdown.is_null() {
            return false;
        }
        let set: extern "C" fn(libc::c_int) = std::mem::transmute(set);
        let shutdown: extern "C" fn() -> libc::c_int = std::mem::transmute(shutdown);
        set(1);
        shutdown();
    }
    true
}
