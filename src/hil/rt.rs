//! What the OS offers a servo thread, tried and reported: the SCHED_FIFO real-time class,
//! memory locked (no page faults in the loop), and the thread pinned to one core.

use serde::Serialize;

/// Which of the three the OS allowed this thread (and process, for the lock).
#[derive(Clone, Copy, Debug, Default, Serialize, serde::Deserialize)]
pub struct RealTime {
    pub sched_fifo: bool,
    pub memory_locked: bool,
    pub pinned_cpu: Option<usize>,
}

/// Tries each for the calling thread: FIFO at `priority`, `mlockall`, pinned to `cpu`.
pub fn try_realtime(priority: i32, cpu: Option<usize>) -> RealTime {
    let mut r = RealTime::default();
    // SAFETY: plain syscalls on the calling thread with valid, initialised arguments.
    unsafe {
        let p = libc::sched_param {
            sched_priority: priority,
        };
        r.sched_fifo = libc::sched_setscheduler(0, libc::SCHED_FIFO, &p) == 0;
        r.memory_locked = libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) == 0;
        if let Some(c) = cpu {
            let mut set: libc::cpu_set_t = std::mem::zeroed();
            libc::CPU_SET(c, &mut set);
            if libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) == 0 {
                r.pinned_cpu = Some(c);
            }
        }
    }
    r
}
