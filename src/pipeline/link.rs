//! A link between two stages: a lock-free SPSC ring of full buffers forward, and a ring of empty
//! buffers back, pre-filled at start, so that steady state allocates nothing.
//!
//! Invariants: every buffer is in exactly one place — the free ring, the forward ring, or owned by
//! one stage — so at most `capacity + spare` buffers ever exist. `closed` is set once by the sender
//! when it will send no more; the receiver ends after it has drained the forward ring.

use crossbeam::utils::CachePadded;
use ringbuf::traits::{Consumer, Observer, Producer, Split};
use ringbuf::{HeapCons, HeapProd, HeapRb};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

/// How long a stage waiting on a full or empty ring sleeps before looking again.
pub const IDLE: std::time::Duration = std::time::Duration::from_micros(100);

/// Shared state of a link. Each field sits on its own cache line: `closed` is read by the receiver
/// on every idle poll and must not share a line with the counter it bumps.
#[derive(Debug, Default)]
struct Shared {
    /// Set (Release) by the sender when it stops; read (Acquire) by the receiver.
    closed: CachePadded<AtomicBool>,
    /// Frames the receiver dropped to catch up (live policy); written by the receiver only.
    dropped: CachePadded<AtomicU64>,
}

/// The sending end: takes empty buffers, sends full ones.
pub struct Sender<T> {
    full: HeapProd<T>,
    free: HeapCons<T>,
    shared: Arc<Shared>,
}

/// The receiving end: receives full buffers, gives them back empty.
pub struct Receiver<T> {
    full: HeapCons<T>,
    free: HeapProd<T>,
    shared: Arc<Shared>,
}

/// A link holding `capacity` frames in flight, with `spare` extra buffers for the two stages to hold.
pub fn link<T: Send>(
    capacity: usize,
    spare: usize,
    mut make: impl FnMut() -> T,
) -> (Sender<T>, Receiver<T>) {
    let total = capacity + spare;
    let (full_p, full_c) = HeapRb::<T>::new(capacity.max(1)).split();
    let (mut free_p, free_c) = HeapRb::<T>::new(total.max(1)).split();
    for _ in 0..total {
        // The ring was made with room for every buffer.
        let _ = free_p.try_push(make());
    }
    let shared = Arc::new(Shared::default());
    (
        Sender {
            full: full_p,
            free: free_c,
            shared: shared.clone(),
        },
        Receiver {
            full: full_c,
            free: free_p,
            shared,
        },
    )
}

impl<T> Sender<T> {
    /// An empty buffer, if one has come back.
    pub fn take(&mut self) -> Option<T> {
        self.free.try_pop()
    }

    /// Send a full buffer; gives it back if the forward ring is full.
    ///
    /// # Errors
    /// The buffer itself, when the ring is full.
    pub fn send(&mut self, item: T) -> Result<(), T> {
        self.full.try_push(item)
    }

    /// Send `item`. When the ring is full: with `wait` false (the live policy) give it back at once;
    /// with `wait` true (lossless) wait for room, unless `give_up()` says the run is ending.
    ///
    /// # Errors
    /// The item itself, when it was not sent.
    pub fn send_or_wait(
        &mut self,
        mut item: T,
        wait: bool,
        give_up: impl Fn() -> bool,
    ) -> Result<(), T> {
        loop {
            match self.send(item) {
                Ok(()) => return Ok(()),
                Err(back) if !wait || give_up() => return Err(back),
                Err(back) => {
                    item = back;
                    std::thread::sleep(IDLE);
                }
            }
        }
    }

    /// Tell the receiver that nothing more will come.
    pub fn close(&self) {
        self.shared.closed.store(true, Ordering::Release);
    }

    /// A guard that closes the link when dropped, also when the stage holding it panics, so that
    /// the stages downstream finish instead of waiting forever.
    pub fn closer(&self) -> Closer {
        Closer(self.shared.clone())
    }
}

/// Closes a link on drop; see [`Sender::closer`].
pub struct Closer(Arc<Shared>);

impl Drop for Closer {
    fn drop(&mut self) {
        self.0.closed.store(true, Ordering::Release);
    }
}

impl<T> Drop for Sender<T> {
    fn drop(&mut self) {
        self.close();
    }
}

impl<T> Receiver<T> {
    /// The oldest full buffer, if any.
    pub fn recv(&mut self) -> Option<T> {
        self.full.try_pop()
    }

    /// The newest full buffer, giving every older one back and counting it as dropped.
    pub fn recv_newest(&mut self) -> Option<T> {
        let mut newest = self.full.try_pop()?;
        while let Some(next) = self.full.try_pop() {
            self.recycle(std::mem::replace(&mut newest, next));
            self.shared.dropped.fetch_add(1, Ordering::Relaxed);
        }
        Some(newest)
    }

    /// Give an empty buffer back to the sender.
    pub fn recycle(&mut self, item: T) {
        // The free ring holds every buffer that exists, so there is always room.
        let _ = self.free.try_push(item);
    }

    /// Whether the sender has closed and everything sent has been received.
    pub fn finished(&self) -> bool {
        self.shared.closed.load(Ordering::Acquire) && self.full.is_empty()
    }

    /// Frames dropped by [`Self::recv_newest`].
    pub fn dropped(&self) -> u64 {
        self.shared.dropped.load(Ordering::Relaxed)
    }
}
