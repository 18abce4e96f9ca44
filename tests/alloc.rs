//! No allocation per camera frame in steady state, shown with a counting allocator. Alone in its
//! test binary, so no other test's allocations are counted.

mod common;

use common::stream::{method, record, setup};
use relight::eval::synthetic::SyntheticCamera;
use relight::pipeline::{Limits, Pace, Policy, ReplayProbe, run};
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicU64, Ordering};

/// Counts allocations.
struct Counting;
static ALLOCATIONS: AtomicU64 = AtomicU64::new(0);
// SAFETY: every call is forwarded unchanged to the system allocator.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: the caller's guarantees are the system allocator's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: as above.
        unsafe { System.dealloc(ptr, layout) }
    }
}
#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn camera_frames_allocate_nothing_in_steady_state() {
    let s = setup();
    let count = |frames: u64| {
        let before = ALLOCATIONS.load(Ordering::Relaxed);
        let dir = tempfile::tempdir().unwrap();
        record(&s, dir.path(), 3);
        let recorded = ALLOCATIONS.load(Ordering::Relaxed);
        let r = run(
            &method(&s),
            Box::new(SyntheticCamera::new(s.day.clone(), 2000.0).unwrap()),
            Box::new(ReplayProbe::open(dir.path(), Pace::Fast, false).unwrap()),
            Box::new(relight::pipeline::NullSink),
            Policy::Lossless,
            Limits {
                duration: None,
                frames: Some(frames),
                ..Default::default()
            },
            2,
        )
        .unwrap();
        assert_eq!(r.frames_out, frames);
        let _ = before;
        ALLOCATIONS.load(Ordering::Relaxed) - recorded
    };
    // A first run makes what a bundle builds once and keeps (the blend's blocked copy of its
    // planes, `blend::blocked`: without this run the 50-frame run counted 550 allocations and
    // the 250-frame one 329, the copy's ~220 in the first), so the two runs compared both start
    // from it. Measured after: 316 and 319.
    count(10);
    let (a, b) = (count(50), count(250));
    eprintln!("allocations: 50 frames {a}, 250 frames {b}");
    // Same lighting updates (one probe recording), five times the camera frames: the difference is
    // what camera frames cost.
    assert!(b.abs_diff(a) < 20, "{a} vs {b}: camera frames allocate");
}
