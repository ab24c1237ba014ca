//! Pinning the calling thread to one CPU for the runtime's timings (`reins bench`), so that
//! the scheduler does not move the step between cores mid-measurement; the previous
//! affinity comes back when the guard drops (threads spawned afterwards, rayon's pool among
//! them, inherit the affinity of the thread that spawns them). Linux only; elsewhere nothing
//! is pinned and the bench says so.

/// Holds the thread on one CPU until dropped.
pub struct Pinned {
    /// The CPU the thread is pinned to, `None` where pinning is not available.
    pub cpu: Option<usize>,
    #[cfg(target_os = "linux")]
    previous: Option<libc::cpu_set_t>,
}

impl Pinned {
    /// Pins the calling thread to the CPU it is running on.
    #[cfg(target_os = "linux")]
    #[allow(unsafe_code)]
    pub fn current_cpu() -> Pinned {
        let size = std::mem::size_of::<libc::cpu_set_t>();
        // SAFETY: `cpu_set_t` is a plain bit array, valid all-zero; `sched_getaffinity` and
        // `sched_setaffinity` read and write exactly `size` bytes of the sets passed, for
        // this thread (pid 0); `sched_getcpu` takes nothing. `CPU_SET` is given an index
        // below `CPU_SETSIZE` (checked).
        unsafe {
            let mut previous: libc::cpu_set_t = std::mem::zeroed();
            if libc::sched_getaffinity(0, size, &mut previous) != 0 {
                return Pinned {
                    cpu: None,
                    previous: None,
                };
            }
            let cpu = libc::sched_getcpu();
            if cpu < 0 || cpu as usize >= libc::CPU_SETSIZE as usize {
                return Pinned {
                    cpu: None,
                    previous: None,
                };
            }
            let mut one: libc::cpu_set_t = std::mem::zeroed();
            libc::CPU_SET(cpu as usize, &mut one);
            if libc::sched_setaffinity(0, size, &one) != 0 {
                return Pinned {
                    cpu: None,
                    previous: None,
                };
            }
            Pinned {
                cpu: Some(cpu as usize),
                previous: Some(previous),
            }
        }
    }

    /// Pinning is Linux only: elsewhere nothing is pinned.
    #[cfg(not(target_os = "linux"))]
    pub fn current_cpu() -> Pinned {
        Pinned { cpu: None }
    }
}

#[cfg(target_os = "linux")]
impl Drop for Pinned {
    #[allow(unsafe_code)]
    fn drop(&mut self) {
        if let Some(previous) = self.previous.take() {
            // SAFETY: as in `current_cpu`: the saved set, `size_of::<cpu_set_t>()` bytes, for
            // this thread.
            unsafe {
                libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &previous);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::Pinned;

    #[test]
    #[cfg(target_os = "linux")]
    fn pinning_holds_one_cpu_and_gives_the_affinity_back() {
        let before = std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1);
        {
            let p = Pinned::current_cpu();
            let cpu = p
                .cpu
                .expect("sched_setaffinity to the current CPU works on Linux");
            // available_parallelism reads the thread's affinity mask on Linux.
            assert_eq!(
                std::thread::available_parallelism().unwrap().get(),
                1,
                "pinned to {cpu}"
            );
        }
        let after = std::thread::available_parallelism().unwrap().get();
        assert_eq!(after, before, "the previous affinity is restored");
    }
}
