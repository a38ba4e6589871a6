//! The part of a node's `realtime` table the node applies itself, once it has joined the bus:
//! the memory lock (it does not survive exec, so the launcher cannot set it) and, in
//! [`crate::NodeContext::run`], the wait strategy.

use pipeline_spec::Realtime;

/// Applies and logs what the node itself owns of `rt`: the memory lock, and a line naming the
/// wait strategy the runner will use.
pub fn apply_in_node(rt: &Realtime) {
    lock_memory(rt);
    if let pipeline_spec::WaitStrategy::Spin { spin_us } = rt.wait {
        tracing::info!("realtime: waits by spinning {spin_us} us on its inputs before parking");
    }
}

/// Locks every page the node has mapped and will map (`mlockall`), logging one line either
/// way. Refused when `RLIMIT_MEMLOCK` is bounded and the node is not privileged: a locked
/// future allocation past that limit would fail mid-run, so the node runs unlocked instead.
fn lock_memory(rt: &Realtime) {
    if !rt.lock_memory {
        return;
    }
    let mut limit = libc::rlimit { rlim_cur: 0, rlim_max: 0 };
    // SAFETY: getrlimit writes into the struct we pass.
    let have_limit = unsafe { libc::getrlimit(libc::RLIMIT_MEMLOCK, &mut limit) } == 0;
    // SAFETY: plain syscall.
    let privileged = unsafe { libc::geteuid() } == 0;
    if !privileged && have_limit && limit.rlim_cur != libc::RLIM_INFINITY {
        tracing::warn!(
            "realtime: memory lock refused (RLIMIT_MEMLOCK is {} KiB); it runs unlocked. \
             Raise it (`ulimit -l unlimited`, limits.conf memlock) or grant CAP_IPC_LOCK",
            limit.rlim_cur / 1024
        );
        return;
    }
    // SAFETY: plain syscall on this process.
    if unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) } == 0 {
        tracing::info!("realtime: memory locked (mlockall current and future)");
    } else {
        let why = std::io::Error::last_os_error();
        tracing::warn!("realtime: memory lock refused ({why}); it runs unlocked. Grant CAP_IPC_LOCK");
    }
}
