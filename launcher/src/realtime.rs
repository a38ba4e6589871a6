//! A node's CPU set and scheduling, applied between fork and exec, and what came of each.
//!
//! The child may only make async-signal-safe calls, so it cannot log. It writes one fixed
//! record per setting (which setting, the errno or 0) into a close-on-exec pipe; `spawn`
//! returns once the child has exec'd, so the parent then reads every record and logs one line
//! per setting. A refusal (no CAP_SYS_NICE, a CPU that does not exist) never stops the node:
//! it runs with the kernel's defaults, and the log says so and what to change.

use pipeline_spec::{Realtime, Scheduling};
use std::os::fd::{AsRawFd, FromRawFd, OwnedFd, RawFd};

/// One setting the child tried.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
enum Setting {
    Affinity = 1,
    Nice = 2,
    Fifo = 3,
}

const RECORD: usize = 5;

/// What the child applies: computed in the parent, plain values the child only copies.
#[derive(Clone, Copy)]
pub(crate) struct ChildPlan {
    affinity: Option<libc::cpu_set_t>,
    nice: Option<i32>,
    fifo_priority: Option<i32>,
    report: RawFd,
}

/// The parent's side of one spawn's report pipe.
pub(crate) struct Report {
    read: OwnedFd,
    write: Option<OwnedFd>,
    asked: Realtime,
}

/// A plan and its report pipe, or `None` when nothing is asked for.
pub(crate) fn plan(rt: &Realtime) -> std::io::Result<Option<(ChildPlan, Report)>> {
    if rt.cpus.is_empty() && rt.nice.is_none() && rt.scheduling == Scheduling::Other {
        return Ok(None);
    }
    let mut fds = [0; 2];
    // SAFETY: `fds` has room for the two descriptors pipe2 writes.
    if unsafe { libc::pipe2(fds.as_mut_ptr(), libc::O_CLOEXEC) } != 0 {
        return Err(std::io::Error::last_os_error());
    }
    // SAFETY: pipe2 just returned these descriptors; nothing else owns them.
    let (read, write) = unsafe { (OwnedFd::from_raw_fd(fds[0]), OwnedFd::from_raw_fd(fds[1])) };
    let affinity = (!rt.cpus.is_empty()).then(|| {
        // SAFETY: cpu_set_t is a plain bit array; all zeroes is the empty set.
        let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
        for &cpu in &rt.cpus {
            if cpu < libc::CPU_SETSIZE as usize {
                // SAFETY: `cpu` is below CPU_SETSIZE, inside the set.
                unsafe { libc::CPU_SET(cpu, &mut set) };
            }
        }
        set
    });
    let fifo_priority = match rt.scheduling {
        Scheduling::Fifo { priority } => Some(priority as i32),
        Scheduling::Other => None,
    };
    let plan = ChildPlan { affinity, nice: rt.nice, fifo_priority, report: write.as_raw_fd() };
    Ok(Some((plan, Report { read, write: Some(write), asked: rt.clone() })))
}

impl ChildPlan {
    /// Applies the plan to the calling process. Runs between fork and exec: only
    /// async-signal-safe calls (syscalls and a `write` to the pipe), no allocation.
    ///
    /// # Safety
    /// Call only in the forked child, before exec.
    pub(crate) unsafe fn apply(&self) {
        // SAFETY: plain syscalls on the calling process with arguments that live on this frame.
        unsafe {
            if let Some(set) = &self.affinity {
                let rc = libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), set);
                self.record(Setting::Affinity, rc);
            }
            if let Some(nice) = self.nice {
                let rc = libc::setpriority(libc::PRIO_PROCESS, 0, nice);
                self.record(Setting::Nice, rc);
            }
            if let Some(priority) = self.fifo_priority {
                let param = libc::sched_param { sched_priority: priority };
                let rc = libc::sched_setscheduler(0, libc::SCHED_FIFO, &param);
                self.record(Setting::Fifo, rc);
            }
        }
    }

    /// # Safety
    /// Only between fork and exec, like [`ChildPlan::apply`].
    unsafe fn record(&self, setting: Setting, rc: libc::c_int) {
        // SAFETY: errno is thread-local and readable; the record lives on this frame.
        unsafe {
            let errno = if rc == 0 { 0 } else { *libc::__errno_location() };
            let mut record = [0u8; RECORD];
            record[0] = setting as u8;
            record[1..].copy_from_slice(&errno.to_le_bytes());
            libc::write(self.report, record.as_ptr().cast(), RECORD);
        }
    }
}

impl Report {
    /// After `spawn` returned: closes the parent's write end, reads what the child recorded
    /// and logs one line per setting.
    pub(crate) fn log(mut self, node: &str, pid: u32) {
        drop(self.write.take());
        let mut bytes = Vec::new();
        let mut buf = [0u8; 64];
        loop {
            // SAFETY: `buf` is valid for its length; the fd is ours until `self` drops.
            let n = unsafe { libc::read(self.read.as_raw_fd(), buf.as_mut_ptr().cast(), buf.len()) };
            if n <= 0 {
                break;
            }
            bytes.extend_from_slice(&buf[..n as usize]);
        }
        for line in outcome_lines(&self.asked, &bytes) {
            match line {
                Ok(text) => tracing::info!(node, pid, "realtime: {text}"),
                Err(text) => tracing::warn!(node, pid, "realtime: {text}"),
            }
        }
    }
}

/// One line per setting: `Ok` applied, `Err` refused (and what the node runs with instead).
fn outcome_lines(asked: &Realtime, bytes: &[u8]) -> Vec<Result<String, String>> {
    let mut lines = Vec::new();
    for record in bytes.chunks_exact(RECORD) {
        let errno = i32::from_le_bytes(record[1..].try_into().expect("4 bytes"));
        let why = std::io::Error::from_raw_os_error(errno);
        let line = match record[0] {
            x if x == Setting::Affinity as u8 => match errno {
                0 => Ok(format!("cpus {:?} applied", asked.cpus)),
                _ => Err(format!(
                    "cpus {:?} refused ({why}); it runs on any CPU. Use CPUs this machine has (`nproc`)",
                    asked.cpus
                )),
            },
            x if x == Setting::Nice as u8 => {
                let nice = asked.nice.unwrap_or(0);
                match errno {
                    0 => Ok(format!("nice {nice} applied")),
                    _ => Err(format!(
                        "nice {nice} refused ({why}); it runs at nice 0. A negative nice needs CAP_SYS_NICE \
                         or an RLIMIT_NICE (`ulimit -e`)"
                    )),
                }
            }
            x if x == Setting::Fifo as u8 => {
                let priority = match asked.scheduling {
                    Scheduling::Fifo { priority } => priority,
                    Scheduling::Other => 0,
                };
                match errno {
                    0 => Ok(format!("SCHED_FIFO priority {priority} applied")),
                    _ => Err(format!(
                        "SCHED_FIFO priority {priority} refused ({why}); it runs SCHED_OTHER. Grant CAP_SYS_NICE \
                         (`setcap cap_sys_nice+ep`) or an rtprio limit (`ulimit -r {priority}`, limits.conf)"
                    )),
                }
            }
            other => Err(format!("unknown report record {other}")),
        };
        lines.push(line);
    }
    lines
}

#[cfg(test)]
mod tests {
    use super::*;

    fn record(setting: Setting, errno: i32) -> Vec<u8> {
        let mut r = vec![setting as u8];
        r.extend_from_slice(&errno.to_le_bytes());
        r
    }

    #[test]
    fn each_setting_gets_one_line_that_says_what_happened() {
        let asked = Realtime {
            cpus: vec![1],
            scheduling: Scheduling::Fifo { priority: 30 },
            nice: Some(-5),
            ..Default::default()
        };
        let mut bytes = record(Setting::Affinity, 0);
        bytes.extend(record(Setting::Nice, libc::EACCES));
        bytes.extend(record(Setting::Fifo, libc::EPERM));
        let lines = outcome_lines(&asked, &bytes);
        assert_eq!(lines[0], Ok("cpus [1] applied".to_string()));
        let nice = lines[1].as_ref().unwrap_err();
        assert!(nice.contains("nice -5 refused") && nice.contains("runs at nice 0"), "{nice}");
        let fifo = lines[2].as_ref().unwrap_err();
        assert!(fifo.contains("SCHED_FIFO priority 30 refused") && fifo.contains("CAP_SYS_NICE"), "{fifo}");
        assert_eq!(lines.len(), 3);
    }

    #[test]
    fn nothing_asked_needs_no_pipe() {
        assert!(plan(&Realtime::default()).unwrap().is_none());
        let only_memory = Realtime { lock_memory: true, ..Default::default() };
        assert!(plan(&only_memory).unwrap().is_none(), "the node locks its own memory");
    }
}
