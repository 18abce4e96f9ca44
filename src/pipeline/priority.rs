//! The background stages' threads below the per-frame path's.
//!
//! Live, every camera frame must be composited within its frame time, while a lighting update is
//! throughput work that may take longer than a frame (a 4K update is several frame times on two
//! cores) and only needs to finish soon. With both at the same priority the operating system
//! shares the cores evenly between the compositor, the camera source and the lighting's workers, so
//! a busy update delays frames and the live policy drops them. So the lighting stage and the sun
//! stage run their work on pools whose threads are [`BACKGROUND_NICE`] steps nicer than the
//! process: whenever the camera, compositor or sink thread is runnable the scheduler runs it first
//! (a nice-10 thread weighs 110 against 1024 for nice 0 under Linux's fair scheduler), and the
//! lighting takes what is left of the cores. Raising one's own nice value needs no privilege.

/// How many steps nicer than the process the background stages' threads run (Linux: at most 19).
pub const BACKGROUND_NICE: i32 = 10;

/// A pool of `threads` threads named `relight-{name}-{i}`, each lowered by [`BACKGROUND_NICE`] as
/// it starts ([`lower_this_thread`]; a thread whose priority cannot be lowered runs at the
/// process's, with a warning).
///
/// # Errors
/// When the operating system refuses the threads.
pub fn background_pool(
    name: &'static str,
    threads: usize,
) -> Result<rayon::ThreadPool, rayon::ThreadPoolBuildError> {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .thread_name(move |i| format!("relight-{name}-{i}"))
        .start_handler(move |i| {
            if let Err(e) = lower_this_thread(BACKGROUND_NICE) {
                tracing::warn!("relight-{name}-{i} stays at the process's priority: {e}");
            }
        })
        .build()
}

/// Make the calling thread `by` steps nicer (at most 19) and return its nice value after.
///
/// Linux: `setpriority(PRIO_PROCESS, gettid(), …)`, which on Linux sets that one thread's nice
/// value. Elsewhere: an error of kind `Unsupported` (the thread keeps the process's priority).
///
/// # Errors
/// What the operating system answered.
pub fn lower_this_thread(by: i32) -> std::io::Result<i32> {
    #[cfg(target_os = "linux")]
    {
        let now = this_thread_nice()?;
        let target = (now + by.max(0)).min(19);
        // SAFETY: gettid and setpriority have no memory preconditions.
        let rc = unsafe {
            let tid = libc::syscall(libc::SYS_gettid) as libc::id_t;
            libc::setpriority(libc::PRIO_PROCESS, tid, target)
        };
        if rc != 0 {
            return Err(std::io::Error::last_os_error());
        }
        Ok(target)
    }
    #[cfg(not(target_os = "linux"))]
    {
        let _ = by;
        Err(std::io::Error::new(
            std::io::ErrorKind::Unsupported,
            "per-thread priorities are set on Linux only",
        ))
    }
}

/// The calling thread's nice value (Linux).
///
/// # Errors
/// What the operating system answered; `Unsupported` elsewhere.
pub fn this_thread_nice() -> std::io::Result<i32> {
    #[cfg(target_os = "linux")]
    {
        // getpriority may return -1 as a value: errno, cleared before, tells an error apart.
        // SAFETY: errno is this thread's; gettid and getpriority have no memory preconditions.
        unsafe {
            *libc::__errno_location() = 0;
            let tid = libc::syscall(libc::SYS_gettid) as libc::id_t;
            let nice = libc::getpriority(libc::PRIO_PROCESS, tid);
            if nice == -1 && *libc::__errno_location() != 0 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(nice)
        }
    }
    #[cfg(not(target_os = "linux"))]
    {
        Err(std::io::Error::new(
            std::io::ErrorKind::Unsupported,
            "per-thread priorities are read on Linux only",
        ))
    }
}

#[cfg(all(test, target_os = "linux"))]
mod tests {
    use super::*;

    #[test]
    fn a_background_pools_threads_are_nicer_than_the_caller_and_the_caller_is_unchanged() {
        let before = this_thread_nice().expect("the caller's nice value");
        let pool = background_pool("test", 2).expect("pool");
        // Every worker (a broadcast runs once on each), not only the one `install` lands on.
        let nice: Vec<i32> = pool.broadcast(|_| this_thread_nice().expect("a worker's nice"));
        assert_eq!(nice.len(), 2);
        for n in nice {
            assert_eq!(
                n,
                (before + BACKGROUND_NICE).min(19),
                "a worker's nice value"
            );
        }
        assert_eq!(
            this_thread_nice().expect("the caller's"),
            before,
            "the caller lowered"
        );
    }

    #[test]
    fn lowering_stops_at_19() {
        std::thread::spawn(|| {
            let a = lower_this_thread(15).expect("first");
            let b = lower_this_thread(15).expect("second");
            assert!(a <= 19 && b == 19, "{a} then {b}");
            assert_eq!(this_thread_nice().expect("nice"), 19);
        })
        .join()
        .expect("thread");
    }
}
