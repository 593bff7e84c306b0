//! The environment record: what the kernel actually granted, not what was asked for.

use serde::Serialize;

/// Kernel, real-time patch, scheduling policy, CPU affinity and memory locking as granted.
#[derive(Debug, Clone, Serialize, Default)]
pub struct Environment {
    /// The CPU: model, nominal clock, SIMD width and FP64 peak ([`crate::timing::CpuInfo`]).
    pub cpu: String,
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
    /// `mlockall(MCL_CURRENT | MCL_FUTURE)` was asked for and granted.
    pub mlockall_granted: bool,
    /// glibc told never to hand freed heap back to the kernel (`M_TRIM_THRESHOLD` = -1,
    /// `M_MMAP_MAX` = 0), so that a free on a helper thread cannot unmap pages and send a TLB
    /// shoot-down to the step thread's CPU. Done together with the memory lock.
    pub heap_trim_disabled: bool,
    /// Stack of the step thread touched (faulted in) before the loop, KiB.
    pub stack_prefaulted_kib: u64,
    /// CPUs the step thread may run on, as granted (read back after the request).
    pub step_thread_cpu_affinity: Vec<usize>,
    /// CPUs the helper threads (report thread) may run on, as granted.
    pub helper_cpu_affinity: Vec<usize>,
    /// CPUs the plant's own worker thread (`[aero] threads = 2`) was placed on: the helper
    /// CPUs, off the step thread's; empty when the plant has no worker or nothing was asked.
    pub plant_worker_cpu_affinity: Vec<usize>,
    /// Calibrated best time of the CPU speedometer's probe on the step thread, µs
    /// ([`crate::timing::speed`]; `None` when not calibrated: not realtime).
    pub speed_probe_best_us: Option<f64>,
    /// The report thread polls its channel (it has CPUs apart from the step thread's) instead
    /// of being woken by the step thread ([`crate::timing::writer`]).
    pub report_thread_polls: bool,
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

/// Which CPUs the step thread and the helper threads are asked to run on.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize)]
pub struct Placement {
    /// Empty: leave the step thread where it is.
    pub step_cpus: Vec<usize>,
    /// Empty: leave the helpers where they are.
    pub helper_cpus: Vec<usize>,
}

impl Placement {
    /// From the configured `cpu_affinity`: empty asks for nothing; one CPU puts every thread on
    /// it; two or more give the step thread the last one to itself and the helper threads the
    /// others, so that a helper never takes the step thread's CPU (nor its caches) away.
    pub fn from_config(cpus: &[usize]) -> Self {
        match cpus {
            [] => Self::default(),
            [one] => Self {
                step_cpus: vec![*one],
                helper_cpus: vec![*one],
            },
            [rest @ .., last] => Self {
                step_cpus: vec![*last],
                helper_cpus: rest.to_vec(),
            },
        }
    }
}

/// CPUs online (not those this thread may use: `available_parallelism` would count the
/// affinity).
pub fn online_cpus() -> usize {
    // SAFETY: plain sysconf query.
    unsafe { libc::sysconf(libc::_SC_NPROCESSORS_ONLN) }.max(1) as usize
}

/// Restricts the calling thread (not the whole process) to `cpus`; an empty list does nothing.
pub fn set_thread_affinity(cpus: &[usize]) -> Result<(), String> {
    if cpus.is_empty() {
        return Ok(());
    }
    if let Some(c) = cpus.iter().find(|&&c| c >= libc::CPU_SETSIZE as usize) {
        return Err(format!("CPU {c} is beyond CPU_SETSIZE"));
    }
    // SAFETY: a zeroed cpu_set_t is a valid empty set; every CPU number is below CPU_SETSIZE;
    // pid 0 is the calling thread.
    let rc = unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        for &c in cpus {
            libc::CPU_SET(c, &mut set);
        }
        libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set)
    };
    if rc != 0 {
        return Err(format!(
            "CPU affinity {cpus:?}: {}",
            std::io::Error::last_os_error()
        ));
    }
    Ok(())
}

/// Locks every current and future page of the process in memory (`mlockall(MCL_CURRENT |
/// MCL_FUTURE)`: no page of the step path can be paged out or faulted in lazily later), and
/// on success tells glibc to keep freed heap instead of trimming or unmapping it, so that the
/// heap stays locked and a free never costs an `munmap` with its TLB shoot-down IPIs to the
/// other CPUs. Returns the refusal in words.
///
/// Not attempted when the locked-memory limit is finite and the process is not privileged
/// (root, which holds `CAP_IPC_LOCK`, is exempt from the limit): `MCL_FUTURE` would then make
/// any later allocation past the limit fail, which would turn a tuning option into a crash.
pub fn lock_memory() -> Result<(), String> {
    let mut lim = libc::rlimit {
        rlim_cur: 0,
        rlim_max: 0,
    };
    // SAFETY: `lim` is a valid rlimit for the call to write; geteuid has no preconditions.
    let (rc, euid) = unsafe {
        (
            libc::getrlimit(libc::RLIMIT_MEMLOCK, &mut lim),
            libc::geteuid(),
        )
    };
    if rc == 0 && lim.rlim_cur != libc::RLIM_INFINITY && euid != 0 {
        return Err(format!(
            "mlockall not attempted: RLIMIT_MEMLOCK is {} bytes and the process is not root, so \
             locking future pages could make later allocations fail (raise the limit, e.g. \
             `ulimit -l unlimited`)",
            lim.rlim_cur
        ));
    }
    // SAFETY: plain system call with flags.
    let rc = unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) };
    if rc != 0 {
        return Err(format!("mlockall: {}", std::io::Error::last_os_error()));
    }
    Ok(())
}

/// glibc: never give freed heap back to the kernel and never serve a large allocation with its
/// own mapping (the classic real-time settings `M_TRIM_THRESHOLD = -1`, `M_MMAP_MAX = 0`).
/// Returns whether both were accepted.
pub fn disable_heap_trim() -> bool {
    // SAFETY: mallopt only changes allocator parameters; both are documented glibc options.
    unsafe {
        libc::mallopt(libc::M_TRIM_THRESHOLD, -1) == 1 && libc::mallopt(libc::M_MMAP_MAX, 0) == 1
    }
}

/// Touches `kib` KiB of the calling thread's stack so that those pages are faulted in (and,
/// with the memory locked, stay) before the loop needs them. Returns the KiB touched.
#[inline(never)]
pub fn prefault_stack(kib: usize) -> u64 {
    const CHUNK: usize = 16 * 1024;
    #[inline(never)]
    fn touch(left: usize) {
        let mut buf = [0u8; CHUNK];
        // Writes that the optimiser must keep: one per 4 KiB page.
        for i in (0..CHUNK).step_by(4096) {
            // SAFETY: `i` is inside `buf`.
            unsafe { std::ptr::write_volatile(buf.as_mut_ptr().add(i), 1) };
        }
        std::hint::black_box(&buf);
        if left > CHUNK {
            touch(left - CHUNK);
        }
    }
    let bytes = kib * 1024;
    touch(bytes);
    (bytes.div_ceil(CHUNK) * CHUNK / 1024) as u64
}

/// Page faults and context switches of the calling thread (`getrusage(RUSAGE_THREAD)`).
#[derive(Debug, Clone, Copy, Default, Serialize, PartialEq, Eq)]
pub struct ThreadUsage {
    pub minor_faults: u64,
    pub major_faults: u64,
    pub voluntary_switches: u64,
    pub involuntary_switches: u64,
}

impl ThreadUsage {
    /// The calling thread's counters now (zeros if the call fails).
    pub fn now() -> Self {
        // SAFETY: a zeroed rusage is valid and writable; RUSAGE_THREAD is Linux's.
        unsafe {
            let mut r: libc::rusage = std::mem::zeroed();
            if libc::getrusage(libc::RUSAGE_THREAD, &mut r) != 0 {
                return Self::default();
            }
            Self {
                minor_faults: r.ru_minflt as u64,
                major_faults: r.ru_majflt as u64,
                voluntary_switches: r.ru_nvcsw as u64,
                involuntary_switches: r.ru_nivcsw as u64,
            }
        }
    }
    /// Counts from `earlier` to `self`.
    pub fn since(&self, earlier: &Self) -> Self {
        Self {
            minor_faults: self.minor_faults.saturating_sub(earlier.minor_faults),
            major_faults: self.major_faults.saturating_sub(earlier.major_faults),
            voluntary_switches: self
                .voluntary_switches
                .saturating_sub(earlier.voluntary_switches),
            involuntary_switches: self
                .involuntary_switches
                .saturating_sub(earlier.involuntary_switches),
        }
    }
}

/// What the step thread was granted by [`request_step_thread`].
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct StepThreadGrant {
    /// What was asked for and refused, in words.
    pub refused: Vec<String>,
    pub mlockall_granted: bool,
    pub heap_trim_disabled: bool,
    pub stack_prefaulted_kib: u64,
}

/// Stack touched before the loop when memory is locked, KiB: far more than the step path
/// uses (its buffers live in the plant's workspace on the heap), far less than the 8 MiB
/// main-thread stack.
pub const PREFAULT_STACK_KIB: usize = 512;

/// Asks, for the calling thread (the step thread), for what the config requests: the CPUs
/// `step_cpus`, SCHED_FIFO at `priority` (0: keep the normal policy) and, process-wide, locked
/// memory with the heap kept ([`lock_memory`], [`disable_heap_trim`]) and the stack faulted in
/// ([`prefault_stack`]). Call it after the helper threads are spawned, so that they inherit
/// neither the step thread's CPU nor its priority. Never fails; refusals are returned in words.
pub fn request_step_thread(priority: i32, lock: bool, step_cpus: &[usize]) -> StepThreadGrant {
    let mut g = StepThreadGrant::default();
    if let Err(e) = set_thread_affinity(step_cpus) {
        g.refused.push(e);
    }
    if priority > 0 {
        let param = libc::sched_param {
            sched_priority: priority,
        };
        // SAFETY: `param` is a valid sched_param; pid 0 is the calling thread.
        let rc = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
        if rc != 0 {
            g.refused.push(format!(
                "SCHED_FIFO priority {priority}: {}",
                std::io::Error::last_os_error()
            ));
        }
    }
    if lock {
        match lock_memory() {
            Ok(()) => {
                g.mlockall_granted = true;
                g.heap_trim_disabled = disable_heap_trim();
                if !g.heap_trim_disabled {
                    g.refused
                        .push("mallopt(M_TRIM_THRESHOLD/M_MMAP_MAX) refused".into());
                }
            }
            Err(e) => g.refused.push(e),
        }
        g.stack_prefaulted_kib = prefault_stack(PREFAULT_STACK_KIB);
    }
    g
}

impl Environment {
    /// Reads the environment of the calling thread as it is now; `refused`: what was asked
    /// for and refused, in words.
    pub fn capture(refused: Vec<String>) -> Self {
        Self::capture_with(StepThreadGrant {
            refused,
            ..StepThreadGrant::default()
        })
    }

    /// Reads the environment of the calling thread (the step thread) as it is now, with what
    /// it was granted; the helper affinity is the calling thread's until the caller sets it.
    pub fn capture_with(grant: StepThreadGrant) -> Self {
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
            cpu: crate::timing::CpuInfo::read().to_string(),
            kernel_release: read_trim("/proc/sys/kernel/osrelease"),
            kernel_version,
            realtime_patch,
            cpus_online: online_cpus(),
            scheduling_policy: policy_name(policy),
            scheduling_priority: prio,
            cpu_affinity: current_affinity(),
            memory_locked: vmlck_kib > 0,
            memory_locked_kib: vmlck_kib,
            mlockall_granted: grant.mlockall_granted,
            heap_trim_disabled: grant.heap_trim_disabled,
            stack_prefaulted_kib: grant.stack_prefaulted_kib,
            step_thread_cpu_affinity: current_affinity(),
            helper_cpu_affinity: current_affinity(),
            plant_worker_cpu_affinity: Vec::new(),
            speed_probe_best_us: None,
            report_thread_polls: false,
            sched_rt_runtime_us: read_trim("/proc/sys/kernel/sched_rt_runtime_us")
                .parse()
                .unwrap_or(0),
            sched_rt_period_us: read_trim("/proc/sys/kernel/sched_rt_period_us")
                .parse()
                .unwrap_or(0),
            refused: grant.refused,
        }
    }

    /// One line for the console.
    pub fn summary(&self) -> String {
        format!(
            "kernel {} ({}), {} CPU(s), policy {} prio {}, step thread on {:?}, helpers on {:?}, memory {}{}",
            self.kernel_release,
            if self.realtime_patch {
                "PREEMPT_RT"
            } else {
                "no RT patch"
            },
            self.cpus_online,
            self.scheduling_policy,
            self.scheduling_priority,
            self.step_thread_cpu_affinity,
            self.helper_cpu_affinity,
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
        let e = Environment::capture_with(request_step_thread(0, false, &[]));
        assert!(!e.cpu_affinity.is_empty());
        assert!(e.refused.is_empty());
        assert!(!e.kernel_release.is_empty());
    }

    /// The placement rule of `[server] cpu_affinity` (config/README.md): nothing asked for an
    /// empty list, every thread on a single CPU, and with two or more the last CPU for the step
    /// thread alone and the others for the helpers.
    #[test]
    fn placement_from_config() {
        assert_eq!(Placement::from_config(&[]), Placement::default());
        let one = Placement::from_config(&[3]);
        assert_eq!((one.step_cpus, one.helper_cpus), (vec![3], vec![3]));
        let three = Placement::from_config(&[0, 2, 5]);
        assert_eq!((three.step_cpus, three.helper_cpus), (vec![5], vec![0, 2]));
    }

    /// sched_setaffinity(2) on a thread restricts that thread only: a helper thread pinned to
    /// one allowed CPU reads back exactly that CPU, while the thread that started it keeps its
    /// own set. A CPU beyond CPU_SETSIZE is refused in words, not by a panic.
    #[test]
    fn thread_affinity_is_per_thread_and_read_back() {
        let before = current_affinity();
        let want = *before.last().unwrap();
        let got = std::thread::spawn(move || {
            set_thread_affinity(&[want]).unwrap();
            current_affinity()
        })
        .join()
        .unwrap();
        assert_eq!(got, vec![want]);
        assert_eq!(current_affinity(), before);
        assert!(set_thread_affinity(&[libc::CPU_SETSIZE as usize]).is_err());
        assert!(set_thread_affinity(&[]).is_ok());
    }

    /// Faults and switches only grow (getrusage(2), RUSAGE_THREAD): touching 64 fresh pages of a
    /// new 256 KiB buffer costs this thread at least one minor fault (a fresh anonymous mapping
    /// is faulted in on first write, mmap(2)), and `since` gives the difference.
    #[test]
    fn thread_usage_counts_faults() {
        let u0 = ThreadUsage::now();
        let mut v = vec![0u8; 256 * 1024];
        for i in (0..v.len()).step_by(4096) {
            // SAFETY: `i` is inside `v`.
            unsafe { std::ptr::write_volatile(v.as_mut_ptr().add(i), 1) };
        }
        std::hint::black_box(&v);
        let d = ThreadUsage::now().since(&u0);
        assert!(d.minor_faults >= 1, "{d:?}");
        assert_eq!(u0.since(&ThreadUsage::now()).minor_faults, 0);
    }

    /// The stack prefault touches the whole 16 KiB chunks that cover the request.
    #[test]
    fn prefault_reports_what_it_touched() {
        assert_eq!(prefault_stack(64), 64);
        assert_eq!(prefault_stack(65), 80);
    }
}
