//! The environment record: what the kernel actually granted, not what was asked for.

use serde::Serialize;

/// Kernel, real-time patch, scheduling policy, CPU affinity and memory locking as granted.
#[derive(Debug, Clone, Serialize, Default)]
pub struct Environment {
    pub kernel_release: String,
    pub kernel_version: String,
    /// PREEMPT_RT kernel (`/sys/kernel/realtime` = 1 or `PREEMPT_RT` in the version string).
    pub realtime_patch: bool,
    pub cpus_online: usize,
    /// Scheduling policy of the calling thread (`SCHED_OTHER`, `SCHED_FIFO`, …).
    pub scheduling_policy: String,
    pub scheduling_priority: i32,
    /// CPUs the calling thread may run on.
    pub cpu_affinity: Vec<usize>,
    /// Memory locked (`VmLck` of /proc/self/status above zero).
    pub memory_locked: bool,
    pub memory_locked_kib: u64,
    /// Real-time throttling: runtime per period, µs (`-1` = off).
    pub sched_rt_runtime_us: i64,
    pub sched_rt_period_us: i64,
    /// What was asked for and refused, in words.
    pub refused: Vec<String>,
}

fn read_trim(path: &str) -> String {
    std::fs::read_to_string(path)
        .map(|s| s.trim().to_string())
        .unwrap_or_default()
}

fn policy_name(p: i32) -> String {
    match p {
        libc::SCHED_OTHER => "SCHED_OTHER".into(),
        libc::SCHED_FIFO => "SCHED_FIFO".into(),
        libc::SCHED_RR => "SCHED_RR".into(),
        libc::SCHED_BATCH => "SCHED_BATCH".into(),
        libc::SCHED_IDLE => "SCHED_IDLE".into(),
        other => format!("policy {other}"),
    }
}

/// CPUs the calling thread may run on.
pub fn current_affinity() -> Vec<usize> {
    // SAFETY: a zeroed cpu_set_t is a valid empty set; the size passed matches it.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        if libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut set) != 0 {
            return Vec::new();
        }
        (0..libc::CPU_SETSIZE as usize)
            .filter(|&c| libc::CPU_ISSET(c, &set))
            .collect()
    }
}

/// Asks for what the config requests (SCHED_FIFO priority, CPU pinning, locked memory) for the
/// calling thread/process. Returns what was refused, in words; never fails.
pub fn apply_requests(priority: i32, lock_memory: bool, cpus: &[usize]) -> Vec<String> {
    let mut refused = Vec::new();
    if !cpus.is_empty() {
        // SAFETY: a zeroed cpu_set_t is a valid empty set; CPU numbers are < 1024 (validated).
        let rc = unsafe {
            let mut set: libc::cpu_set_t = std::mem::zeroed();
            for &c in cpus {
                libc::CPU_SET(c, &mut set);
            }
            libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set)
        };
        if rc != 0 {
            refused.push(format!(
                "CPU affinity {cpus:?}: {}",
                std::io::Error::last_os_error()
            ));
        }
    }
    if priority > 0 {
        let param = libc::sched_param {
            sched_priority: priority,
        };
        // SAFETY: `param` is a valid sched_param.
        let rc = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
        if rc != 0 {
            refused.push(format!(
                "SCHED_FIFO priority {priority}: {}",
                std::io::Error::last_os_error()
            ));
        }
    }
    if lock_memory {
        // SAFETY: plain system call with flags.
        let rc = unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) };
        if rc != 0 {
            refused.push(format!("mlockall: {}", std::io::Error::last_os_error()));
        }
    }
    refused
}

impl Environment {
    /// Reads the environment of the calling thread as it is now.
    pub fn capture(refused: Vec<String>) -> Self {
        let kernel_version = read_trim("/proc/sys/kernel/version");
        let realtime_patch =
            read_trim("/sys/kernel/realtime") == "1" || kernel_version.contains("PREEMPT_RT");
        // SAFETY: plain queries of the calling thread.
        let (policy, prio) = unsafe {
            let p = libc::sched_getscheduler(0);
            let mut param = libc::sched_param { sched_priority: 0 };
            libc::sched_getparam(0, &mut param);
            (p, param.sched_priority)
        };
        let vmlck_kib = read_trim("/proc/self/status")
            .lines()
            .find(|l| l.starts_with("VmLck:"))
            .and_then(|l| l.split_whitespace().nth(1).and_then(|v| v.parse().ok()))
            .unwrap_or(0);
        Self {
            kernel_release: read_trim("/proc/sys/kernel/osrelease"),
            kernel_version,
            realtime_patch,
            cpus_online: std::thread::available_parallelism()
                .map(|n| n.get())
                .unwrap_or(1),
            scheduling_policy: policy_name(policy),
            scheduling_priority: prio,
            cpu_affinity: current_affinity(),
            memory_locked: vmlck_kib > 0,
            memory_locked_kib: vmlck_kib,
            sched_rt_runtime_us: read_trim("/proc/sys/kernel/sched_rt_runtime_us")
                .parse()
                .unwrap_or(0),
            sched_rt_period_us: read_trim("/proc/sys/kernel/sched_rt_period_us")
                .parse()
                .unwrap_or(0),
            refused,
        }
    }

    /// One line for the console.
    pub fn summary(&self) -> String {
        format!(
            "kernel {} ({}), {} CPU(s), policy {} prio {}, affinity {:?}, memory {}{}",
            self.kernel_release,
            if self.realtime_patch {
                "PREEMPT_RT"
            } else {
                "no RT patch"
            },
            self.cpus_online,
            self.scheduling_policy,
            self.scheduling_priority,
            self.cpu_affinity,
            if self.memory_locked {
                "locked"
            } else {
                "not locked"
            },
            if self.refused.is_empty() {
                String::new()
            } else {
                format!("; refused: {}", self.refused.join("; "))
            }
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// With nothing requested the thread keeps the normal policy and at least one CPU
    /// (Linux sched(7): new processes start SCHED_OTHER unless a parent changed it).
    #[test]
    fn capture_reads_the_thread() {
        let e = Environment::capture(apply_requests(0, false, &[]));
        assert!(!e.cpu_affinity.is_empty());
        assert!(e.refused.is_empty());
        assert!(!e.kernel_release.is_empty());
    }
}
