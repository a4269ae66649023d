//! One CPU for a lockstep flight's sim and air.
//!
//! A lockstep flight is one chain: the sim publishes a state, air answers
//! it, the sim steps, and so on; nothing of it runs in parallel. Each
//! state's round trip wakes four threads (the two Zenoh receivers and the
//! two threads they hand the message to), and on a VM a wake-up of another,
//! halted, vCPU costs tens of microseconds — most of a lab state's 0.3 ms.
//! With sim and air on one CPU every wake-up is local: a lab flight runs
//! 27–30× real time instead of 21–24× (BENCHMARKS.md, "lockstep speed").
//!
//! A [`CpuSlot`] is one CPU of this process's affinity set, held for one
//! flight through an advisory lock on a per-user file in the temp folder,
//! so flights of concurrent ground processes (parallel tests, two `run`s)
//! never share a CPU: two chains on one CPU run at half speed each, slower
//! than the kernel's own placement. With every CPU held (more flights than
//! CPUs), on one CPU, or off Linux, a flight gets no slot and the kernel
//! places it. The lock goes with the slot, or with the process.
//!
//! While it holds slots, ground's own threads (its Zenoh session, the
//! recorder) stay off their CPUs when any other is left: a run on a 2-CPU
//! machine with one flight at a time gains another tenth. Children spawned
//! without a slot get the whole set back.

use std::collections::BTreeSet;
use std::fs::{File, OpenOptions};
use std::path::PathBuf;
use std::sync::{Mutex, OnceLock};

/// The placement flag of `demo`, `run` and `soak`.
#[derive(clap::Args, Clone, Debug, Default)]
pub struct PinArgs {
    /// Lockstep: leave sim and air where the kernel puts them, instead of
    /// on one CPU held for the flight (a free one; none free, unpinned).
    #[arg(long)]
    pub no_pin: bool,
}

/// A CPU held for one flight (released when dropped).
#[derive(Debug)]
pub struct CpuSlot {
    cpu: usize,
    _lock: File,
}

/// The CPUs this process was given, read before it confined itself.
fn given_cpus() -> &'static [usize] {
    static GIVEN: OnceLock<Vec<usize>> = OnceLock::new();
    GIVEN.get_or_init(affinity::allowed_cpus)
}

/// The CPUs this process's slots hold.
fn held() -> std::sync::MutexGuard<'static, BTreeSet<usize>> {
    static HELD: Mutex<BTreeSet<usize>> = Mutex::new(BTreeSet::new());
    HELD.lock().unwrap_or_else(|p| p.into_inner())
}

/// Move every thread of this process to the given CPUs its slots do not
/// hold (all of them when none is left).
fn place_this_process(held: &BTreeSet<usize>) {
    let free: Vec<usize> = given_cpus().iter().copied().filter(|c| !held.contains(c)).collect();
    affinity::place_threads(if free.is_empty() { given_cpus() } else { &free });
}

impl CpuSlot {
    /// The first given CPU that no other flight holds; `None` when there is
    /// none to have (see the module doc).
    pub fn acquire() -> Option<CpuSlot> {
        let cpus = given_cpus();
        if cpus.len() < 2 {
            return None;
        }
        let mut held = held();
        let slot = cpus.iter().find_map(|&cpu| {
            let file =
                OpenOptions::new().create(true).truncate(false).write(true).open(lock_path(cpu));
            let file = file.ok()?;
            file.try_lock().ok()?;
            Some(CpuSlot { cpu, _lock: file })
        })?;
        held.insert(slot.cpu);
        place_this_process(&held);
        Some(slot)
    }

    #[cfg(test)]
    pub fn cpu(&self) -> usize {
        self.cpu
    }
}

impl Drop for CpuSlot {
    fn drop(&mut self) {
        let mut held = held();
        held.remove(&self.cpu);
        place_this_process(&held);
    }
}

/// Make `command`'s process (every thread it starts) run on `slot`'s CPU,
/// or without one on every CPU this process was given.
pub fn confine(command: &mut std::process::Command, slot: Option<&CpuSlot>) {
    match slot {
        Some(s) => affinity::confine(command, &[s.cpu]),
        None if !held().is_empty() => affinity::confine(command, given_cpus()),
        None => {}
    }
}

/// The lock file of `cpu`, one per user (the temp folder may be shared).
fn lock_path(cpu: usize) -> PathBuf {
    std::env::temp_dir().join(format!("rrtqx-cpu{cpu}-uid{}.lock", affinity::uid()))
}

#[cfg(target_os = "linux")]
mod affinity {
    use std::os::unix::process::CommandExt;

    /// The CPUs the calling thread may run on, in order.
    pub fn allowed_cpus() -> Vec<usize> {
        // SAFETY: a zeroed cpu_set_t is an empty set; sched_getaffinity(2)
        // writes at most its size into it.
        let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
        if unsafe { libc::sched_getaffinity(0, std::mem::size_of_val(&set), &mut set) } != 0 {
            return Vec::new();
        }
        (0..libc::CPU_SETSIZE as usize).filter(|&c| unsafe { libc::CPU_ISSET(c, &set) }).collect()
    }

    fn cpu_set(cpus: &[usize]) -> libc::cpu_set_t {
        // SAFETY: as above; CPU_SET writes one bit inside the set (the
        // CPUs came from sched_getaffinity, below CPU_SETSIZE).
        let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
        for &c in cpus {
            unsafe { libc::CPU_SET(c, &mut set) };
        }
        set
    }

    /// Every thread of this process (those it starts later inherit it).
    /// A thread that ended meanwhile, or a refusal, is left as it is:
    /// placement is for speed only.
    pub fn place_threads(cpus: &[usize]) {
        let set = cpu_set(cpus);
        let Ok(tasks) = std::fs::read_dir("/proc/self/task") else { return };
        for tid in tasks.flatten().filter_map(|t| t.file_name().to_str()?.parse::<i32>().ok()) {
            // SAFETY: sched_setaffinity(2) on a thread id of this process.
            unsafe { libc::sched_setaffinity(tid, std::mem::size_of_val(&set), &set) };
        }
    }

    pub fn confine(command: &mut std::process::Command, cpus: &[usize]) {
        let set = cpu_set(cpus);
        // SAFETY: between fork and exec the closure makes one system call
        // (async-signal-safe) on a set built before the fork. A refusal
        // (a CPU taken away meanwhile) leaves the child where the kernel
        // puts it.
        unsafe {
            command.pre_exec(move || {
                libc::sched_setaffinity(0, std::mem::size_of_val(&set), &set);
                Ok(())
            });
        }
    }

    pub fn uid() -> u32 {
        // SAFETY: getuid(2) cannot fail.
        unsafe { libc::getuid() }
    }
}

#[cfg(not(target_os = "linux"))]
mod affinity {
    pub fn allowed_cpus() -> Vec<usize> {
        Vec::new()
    }
    pub fn place_threads(_cpus: &[usize]) {}
    pub fn confine(_command: &mut std::process::Command, _cpus: &[usize]) {}
    pub fn uid() -> u32 {
        0
    }
}

#[cfg(all(test, target_os = "linux"))]
mod tests {
    use super::*;

    /// The CPUs a child of this process is allowed (`Cpus_allowed_list`).
    fn child_cpus(slot: Option<&CpuSlot>) -> String {
        let mut command = std::process::Command::new("sh");
        command.args(["-c", "grep Cpus_allowed_list /proc/self/status"]);
        confine(&mut command, slot);
        let out = command.output().expect("running sh");
        let said = String::from_utf8_lossy(&out.stdout).to_string();
        said.split_whitespace().last().unwrap_or_default().to_string()
    }

    /// One test, not several: the slots and this process's placement are
    /// process-wide.
    #[test]
    fn slots_hold_distinct_cpus_place_their_children_and_keep_ground_off_them() {
        let given = given_cpus().to_vec();
        assert!(!given.is_empty(), "this process runs somewhere");
        if given.len() < 2 {
            assert!(CpuSlot::acquire().is_none(), "one CPU: nothing to place");
            return;
        }
        let everywhere = child_cpus(None);
        // Other processes may hold some: take what is left.
        let Some(first) = CpuSlot::acquire() else { return };
        assert_eq!(child_cpus(Some(&first)), first.cpu().to_string(), "the child on its CPU");
        assert_eq!(child_cpus(None), everywhere, "a child without a slot gets every CPU");
        let ground = affinity::allowed_cpus();
        assert!(!ground.contains(&first.cpu()), "ground {ground:?} keeps off {}", first.cpu());
        let mut rest: Vec<CpuSlot> = std::iter::from_fn(CpuSlot::acquire).collect();
        let mut cpus: Vec<usize> = rest.iter().map(CpuSlot::cpu).chain([first.cpu()]).collect();
        assert!(cpus.iter().all(|c| given.contains(c)), "{cpus:?} within {given:?}");
        cpus.sort_unstable();
        cpus.dedup();
        assert_eq!(cpus.len(), rest.len() + 1, "no CPU held twice");
        assert!(CpuSlot::acquire().is_none(), "all taken");
        if rest.len() + 1 == given.len() {
            assert_eq!(affinity::allowed_cpus(), given, "every CPU held: ground anywhere");
        }
        rest.clear();
        drop(first);
        assert_eq!(affinity::allowed_cpus(), given, "no slot: ground back everywhere");
        assert!(CpuSlot::acquire().is_some(), "released on drop");
    }
}
