//! Real-time settings of a process (`realtime_priority`, `cpu_affinity`, `lock_memory` of a
//! container or a node running alone). Each is applied before the DDS participant exists, so
//! every thread created afterwards inherits it. Where the system does not permit one (no
//! CAP_SYS_NICE, a CPU that does not exist, RLIMIT_MEMLOCK), the process says so clearly —
//! what failed, why, and how to allow it — and continues without it: a simulation or a test
//! machine without privileges still runs, and the report shows the settings are missing.

use crate::config::ProcessSpec;
use tracing::{info, warn};

/// Applies the process's settings (warnings where not permitted; see the module docs).
pub fn apply(p: &ProcessSpec) {
    if let Some(cpus) = &p.cpu_affinity {
        set_affinity(cpus);
    }
    if let Some(prio) = p.realtime_priority {
        set_fifo(prio);
    }
    if p.lock_memory {
        lock_memory();
    }
}

fn set_affinity(cpus: &[usize]) {
    // SAFETY: cpu_set_t is plain data; CPU_ZERO/CPU_SET write inside it.
    let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
    for &c in cpus {
        unsafe { libc::CPU_SET(c, &mut set) };
    }
    // SAFETY: plain syscall on the calling thread with a valid set.
    let rc = unsafe { libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) };
    if rc != 0 {
        warn!(
            "cannot pin to CPUs {cpus:?}: {} (running on every CPU)",
            std::io::Error::last_os_error()
        );
    } else {
        info!("pinned to CPUs {cpus:?}");
    }
}

/// SCHED_FIFO for this process (threads created afterwards inherit it).
fn set_fifo(priority: u8) {
    let param = libc::sched_param {
        sched_priority: priority as i32,
    };
    // SAFETY: plain syscall on the calling process with a valid parameter struct.
    let rc = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
    if rc != 0 {
        warn!(
            "cannot set SCHED_FIFO priority {priority}: {} (needs CAP_SYS_NICE or an RLIMIT_RTPRIO of at least {priority}; running with the default scheduler)",
            std::io::Error::last_os_error()
        );
    } else {
        info!("SCHED_FIFO priority {priority}");
    }
}

fn lock_memory() {
    // With a small RLIMIT_MEMLOCK, MCL_FUTURE would make later allocations fail; then only
    // what is mapped now is locked.
    let mut lim = libc::rlimit {
        rlim_cur: 0,
        rlim_max: 0,
    };
    // SAFETY: plain syscall writing into `lim`.
    let ok = unsafe { libc::getrlimit(libc::RLIMIT_MEMLOCK, &mut lim) } == 0;
    let roomy = ok && (lim.rlim_cur == libc::RLIM_INFINITY || lim.rlim_cur >= 1 << 30);
    let flags = if roomy {
        libc::MCL_CURRENT | libc::MCL_FUTURE
    } else {
        libc::MCL_CURRENT
    };
    // SAFETY: plain syscall.
    let rc = unsafe { libc::mlockall(flags) };
    if rc != 0 {
        warn!(
            "cannot lock memory (mlockall): {} (needs CAP_IPC_LOCK or a larger `ulimit -l`; running unlocked)",
            std::io::Error::last_os_error()
        );
    } else if !roomy {
        warn!(
            "memory locked as mapped now; RLIMIT_MEMLOCK {} KiB is too small to lock future allocations too (raise `ulimit -l`)",
            lim.rlim_cur / 1024
        );
    } else {
        info!("memory locked (current and future)");
    }
}

/// The calling thread back to the default scheduler (threads off the loop: the DDS mirror).
pub fn normal_thread() {
    let param = libc::sched_param { sched_priority: 0 };
    // SAFETY: plain call on the calling thread with a valid parameter struct.
    unsafe {
        libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_OTHER, &param);
    }
}
