//! A link between two stages: a lock-free SPSC ring of full buffers forward, and a ring of empty
//! buffers back, pre-filled at start, so that steady state allocates nothing.
//!
//! Invariants: every buffer is in exactly one place — the free ring, the forward ring, or owned by
//! one stage — so at most `capacity + spare` buffers ever exist. `closed` is set once by the sender
//! when it will send no more; the receiver ends after it has drained the forward ring.
//!
//! **Waiting.** A stage with nothing to do parks its thread ([`Receiver::wait`],
//! [`Sender::wait_for_free`], [`Sender::send_or_wait`]) and the other end unparks it when it sends,
//! closes, receives or recycles: idle costs no CPU. The handshake is Dekker's: the waiter publishes
//! `parked` (SeqCst) and then looks at the ring once more before parking; the other end changes the
//! ring and then reads `parked` (SeqCst), so one of the two sees the other and no wake is lost.
//! Every park also ends after at most [`IDLE`], so that a stage sees a run's stop request (which
//! does not go through the link) within that time.

use crossbeam::utils::CachePadded;
use ringbuf::traits::{Consumer, Observer, Producer, Split};
use ringbuf::{HeapCons, HeapProd, HeapRb};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::Thread;
use std::time::Duration;

/// The longest a waiting stage stays parked before it looks at the run's state again (a stop
/// request, a limit): the delay of a stop, not of frames, which unpark it at once.
pub const IDLE: Duration = Duration::from_millis(5);

/// A thread that may be parked waiting on one end of a link.
#[derive(Debug, Default)]
struct Waiter {
    parked: AtomicBool,
    thread: Mutex<Option<Thread>>,
}

impl Waiter {
    /// Park the calling thread until `ready()`, a wake, or `timeout` (spurious wakes allowed: the
    /// caller looks again).
    fn wait(&self, ready: impl Fn() -> bool, timeout: Duration) {
        {
            let mut t = self.thread.lock().unwrap_or_else(|e| e.into_inner());
            if t.as_ref()
                .is_none_or(|t| t.id() != std::thread::current().id())
            {
                *t = Some(std::thread::current());
            }
        }
        self.parked.store(true, Ordering::SeqCst);
        if !ready() {
            std::thread::park_timeout(timeout);
        }
        self.parked.store(false, Ordering::Relaxed);
    }

    /// Unpark the waiting thread, if one is parked.
    fn wake(&self) {
        if self.parked.load(Ordering::SeqCst)
            && let Some(t) = &*self.thread.lock().unwrap_or_else(|e| e.into_inner())
        {
            t.unpark();
        }
    }
}

/// Shared state of a link. Each field sits on its own cache line: `closed` is read by the receiver
/// on every idle poll and must not share a line with the counter it bumps.
#[derive(Debug, Default)]
struct Shared {
    /// Set (Release) by the sender when it stops; read (Acquire) by the receiver.
    closed: CachePadded<AtomicBool>,
    /// Frames the receiver dropped to catch up (live policy); written by the receiver only.
    dropped: CachePadded<AtomicU64>,
    /// The receiver, waiting for a full buffer (woken by a send or the close).
    receiver: CachePadded<Waiter>,
    /// The sender, waiting for an empty buffer or room ahead (woken by a receive or recycle).
    sender: CachePadded<Waiter>,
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
        self.full.try_push(item)?;
        self.shared.receiver.wake();
        Ok(())
    }

    /// Park until an empty buffer has come back (or at most `timeout`); then [`Self::take`].
    pub fn wait_for_free(&self, timeout: Duration) {
        self.shared.sender.wait(|| !self.free.is_empty(), timeout);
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
                    self.shared.sender.wait(|| !self.full.is_full(), IDLE);
                }
            }
        }
    }

    /// Tell the receiver that nothing more will come.
    pub fn close(&self) {
        self.shared.closed.store(true, Ordering::SeqCst);
        self.shared.receiver.wake();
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
        self.0.closed.store(true, Ordering::SeqCst);
        self.0.receiver.wake();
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
        let item = self.full.try_pop()?;
        self.shared.sender.wake();
        Some(item)
    }

    /// Park until a full buffer is there or the sender has closed (or at most `timeout`); then
    /// [`Self::recv`] or [`Self::finished`].
    pub fn wait(&self, timeout: Duration) {
        self.shared.receiver.wait(
            || !self.full.is_empty() || self.shared.closed.load(Ordering::SeqCst),
            timeout,
        );
    }

    /// The newest full buffer, giving every older one back and counting it as dropped.
    pub fn recv_newest(&mut self) -> Option<T> {
        let mut newest = self.full.try_pop()?;
        self.shared.sender.wake();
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
        self.shared.sender.wake();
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

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Instant;

    /// A parked end is woken by the other end, not by its timeout: each wait below is given 10 s,
    /// and a lost wake would show as a wait of that length (the bound of 5 s says "woken", with
    /// room for a loaded machine; it is not a speed goal).
    #[test]
    fn parked_ends_are_woken_by_the_other_end() {
        let (mut tx, mut rx) = link(1, 0, || 0u32);
        let long = Duration::from_secs(10);
        std::thread::scope(|s| {
            let receiver = s.spawn(move || {
                let mut got = Vec::new();
                let mut waits = Vec::new();
                loop {
                    match rx.recv() {
                        Some(v) => {
                            got.push(v);
                            rx.recycle(v);
                        }
                        None if rx.finished() => break,
                        None => {
                            let t = Instant::now();
                            rx.wait(long);
                            waits.push(t.elapsed());
                        }
                    }
                }
                (got, waits)
            });
            for i in 0..20u32 {
                // Give the receiver time to park, then send; a full ring parks the sender.
                std::thread::sleep(Duration::from_millis(2));
                // An empty buffer first (a u32 here: the one sent in its place is `i`).
                let _empty = loop {
                    match tx.take() {
                        Some(b) => break b,
                        None => tx.wait_for_free(long),
                    }
                };
                tx.send_or_wait(i, true, || false).unwrap();
            }
            tx.close();
            let (got, waits) = receiver.join().unwrap();
            assert_eq!(got, (0..20).collect::<Vec<_>>());
            let worst = waits.iter().max().copied().unwrap_or_default();
            assert!(worst < Duration::from_secs(5), "a wait lasted {worst:?}");
        });
    }
}
