//! A spinning team of threads for the step loop's short parallel passes.
//!
//! A step of the 8,000-sphere bench takes under half a millisecond on two threads and
//! has a few parallel passes (pair and wall forces, then the gather with the kick and
//! drift). Run as rayon fork–joins, the second thread often went to sleep between passes
//! and had to be woken by the kernel (futex wake-ups were about 7 % of the CPU time on
//! two threads), and rayon's work stealing gave each pass's blocks to whichever thread
//! came first, so a core seldom found in its cache the particles it had handled the step
//! before.
//!
//! A [`Team`] keeps its helpers (rayon jobs of the current pool) spinning between
//! passes, and hands out the blocks of a pass from per-thread ranges: thread `k` works
//! through its own range from the front, the same range every step, and only when it is
//! empty takes blocks from the back of the others' ranges. Helpers that see no pass for
//! [`IDLE`] leave, so the pool is free again for rayon work between batches of steps
//! (outputs, neighbour rebuilds); the next pass spawns them again.
//!
//! Which thread runs a block never changes what the block computes, and results are
//! returned in block order, so every pass gives the same numbers on any number of
//! threads. If no helper shows up (the pool is busy elsewhere, or has one thread), the
//! calling thread runs every block itself.

use std::cell::UnsafeCell;
use std::mem::MaybeUninit;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering::*};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// How long a helper spins without a pass before it leaves the team.
pub const IDLE: Duration = Duration::from_micros(500);

/// Most threads a team uses (the calling thread and its helpers).
const MAX_THREADS: usize = 64;

/// A value on its own cache lines, so that two threads' flags do not share one.
#[repr(align(128))]
#[derive(Default)]
struct Padded<T>(T);

/// A pass, type-erased: called with the thread's index in the team.
type Job = *const (dyn Fn(usize) + Sync);

/// The team of one simulation: its helpers' flags and the pass in progress.
pub struct Team {
    /// Number of the current pass (0 before the first).
    epoch: AtomicU64,
    /// Last pass the calling thread has closed: helpers seeing it no longer join.
    closed: AtomicU64,
    /// Per helper: the pass it is running, or 0.
    running: Vec<Padded<AtomicU64>>,
    /// Per helper: whether a job for it is spawned and has not left.
    alive: Vec<Padded<AtomicBool>>,
    /// Set to send every helper away at once.
    dismissed: AtomicBool,
    /// The current pass's work; written only while no helper can read it.
    job: UnsafeCell<Option<Job>>,
    /// Per thread: its range of blocks, `front << 32 | back`, for the current pass.
    ranges: Vec<Padded<AtomicU64>>,
    /// Threads taking part in the current pass.
    threads: AtomicUsize,
    /// Highest helper index ever spawned: every pass waits for all of them that joined it.
    most: AtomicUsize,
    /// Blocks run in the current pass: each thread adds its own count once, when it has
    /// no block left (one shared write a thread a pass, not one a block).
    ran: Padded<AtomicUsize>,
}

// SAFETY: `job` is written by the calling thread only between passes (after every
// helper that joined the previous pass has left it, see `Team::run`) and read by
// helpers only inside a pass they have joined; everything else is atomic.
unsafe impl Sync for Team {}
unsafe impl Send for Team {}

impl std::fmt::Debug for Team {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Team")
            .field("epoch", &self.epoch.load(Relaxed))
            .finish_non_exhaustive()
    }
}

impl Default for Team {
    fn default() -> Self {
        Team {
            epoch: AtomicU64::new(0),
            closed: AtomicU64::new(0),
            running: (0..MAX_THREADS).map(|_| Padded::default()).collect(),
            alive: (0..MAX_THREADS).map(|_| Padded::default()).collect(),
            dismissed: AtomicBool::new(false),
            job: UnsafeCell::new(None),
            ranges: (0..MAX_THREADS).map(|_| Padded::default()).collect(),
            threads: AtomicUsize::new(1),
            most: AtomicUsize::new(0),
            ran: Padded::default(),
        }
    }
}

/// Results written by whichever thread runs each block, read after the pass.
struct Slots<T>(*mut T);
// SAFETY: every index is written by exactly one block, and read only after the pass.
unsafe impl<T: Send> Sync for Slots<T> {}
impl<T> Slots<T> {
    /// # Safety
    /// `i` is in bounds and no other thread touches slot `i` during the pass.
    unsafe fn ptr(&self, i: usize) -> *mut T {
        unsafe { self.0.add(i) }
    }
}

/// Closes the pass when it ends, also when the calling thread's part panics: no helper
/// may still be inside the pass once the borrowed data goes away. Waits for every helper
/// that announced this pass, whether or not the pass counts it.
struct CloseGuard<'a> {
    team: &'a Team,
    epoch: u64,
    helpers: usize,
}

impl Drop for CloseGuard<'_> {
    fn drop(&mut self) {
        self.team.closed.store(self.epoch, SeqCst);
        for k in 1..=self.helpers {
            while self.team.running[k].0.load(SeqCst) == self.epoch {
                std::hint::spin_loop();
            }
        }
    }
}

impl Team {
    /// Send the helpers away now (before rayon work on the pool, such as a rebuild).
    pub fn dismiss(&self) {
        self.dismissed.store(true, SeqCst);
    }

    /// Run `f(b)` for every block `b < n` exactly once, spread over the pool's threads;
    /// `weight`, when given, holds `n + 1` ascending offsets whose differences estimate
    /// the blocks' costs, used to cut the threads' own ranges. Returns the number of
    /// blocks run, as the threads that ran them counted: `n`, which the callers assert
    /// before they read what the blocks wrote.
    pub fn run(
        self: &Arc<Self>,
        n: usize,
        weight: Option<&[usize]>,
        f: &(dyn Fn(usize) + Sync),
    ) -> usize {
        let threads = rayon::current_num_threads()
            .clamp(1, MAX_THREADS)
            .min(n.max(1));
        if threads == 1 {
            (0..n).for_each(f);
            return n;
        }
        self.dismissed.store(false, SeqCst);
        self.most.fetch_max(threads - 1, SeqCst);
        for k in 1..threads {
            if !self.alive[k].0.load(SeqCst) {
                self.alive[k].0.store(true, SeqCst);
                let team = Arc::clone(self);
                rayon::spawn(move || team.serve(k));
            }
        }
        // Cut the ranges: equal counts of blocks, or equal weights when given.
        let mut lo = 0;
        for k in 0..threads {
            let hi = if k + 1 == threads {
                n
            } else {
                match weight {
                    Some(w) => {
                        let target = w[0] + (w[n] - w[0]) * (k + 1) / threads;
                        w.partition_point(|&x| x <= target)
                            .saturating_sub(1)
                            .clamp(lo, n)
                    }
                    None => n * (k + 1) / threads,
                }
            };
            self.ranges[k]
                .0
                .store(((lo as u64) << 32) | hi as u64, SeqCst);
            lo = hi;
        }
        self.threads.store(threads, SeqCst);
        self.ran.0.store(0, SeqCst);
        let job: &(dyn Fn(usize) + Sync) = &|k: usize| self.work(k, threads, f);
        // SAFETY: no helper reads `job` now: every helper that joined the previous pass
        // has left it (the previous `CloseGuard`), and a helper joins a pass only after
        // seeing its epoch, published below. The lifetime is erased; the guard keeps the
        // closure alive until every helper inside this pass has left it.
        unsafe {
            *self.job.get() = Some(std::mem::transmute::<
                &(dyn Fn(usize) + Sync),
                &'static (dyn Fn(usize) + Sync),
            >(job) as Job);
        }
        let epoch = self.epoch.load(Relaxed) + 1;
        let close = CloseGuard {
            team: self,
            epoch,
            helpers: self.most.load(SeqCst),
        };
        self.epoch.store(epoch, SeqCst);
        self.work(0, threads, f);
        // Every helper inside the pass has added its count before it leaves the pass.
        drop(close);
        self.ran.0.load(SeqCst)
    }

    /// Run blocks: first from the front of thread `k`'s own range, then from the backs
    /// of the others'.
    fn work(&self, k: usize, threads: usize, f: &(dyn Fn(usize) + Sync)) {
        let mut ran = 0;
        while let Some(b) = self.take(k, true) {
            f(b);
            ran += 1;
        }
        for d in 1..threads {
            let other = (k + d) % threads;
            while let Some(b) = self.take(other, false) {
                f(b);
                ran += 1;
            }
        }
        self.ran.0.fetch_add(ran, SeqCst);
    }

    /// Take one block from range `k`, from its front or its back.
    fn take(&self, k: usize, front: bool) -> Option<usize> {
        let r = &self.ranges[k].0;
        let mut cur = r.load(Acquire);
        loop {
            let (lo, hi) = (cur >> 32, cur & 0xffff_ffff);
            if lo >= hi {
                return None;
            }
            let (next, b) = if front {
                (((lo + 1) << 32) | hi, lo)
            } else {
                ((lo << 32) | (hi - 1), hi - 1)
            };
            match r.compare_exchange_weak(cur, next, AcqRel, Acquire) {
                Ok(_) => return Some(b as usize),
                Err(now) => cur = now,
            }
        }
    }

    /// A helper's loop: join each new pass, spin between passes, leave when idle.
    fn serve(&self, k: usize) {
        let mut seen = 0;
        let mut since = Instant::now();
        let mut spins = 0u32;
        loop {
            let e = self.epoch.load(Acquire);
            if e != seen {
                seen = e;
                // Announce, then check the pass is still open (the calling thread
                // closes, then waits for announced helpers: one of the two sees the other).
                self.running[k].0.store(e, SeqCst);
                // The calling thread waits for every announced helper before it ends the
                // pass, so while the pass is open, `threads` and `job` are this pass's. A
                // helper beyond the pass's thread count stays out of it.
                if self.closed.load(SeqCst) < e && k < self.threads.load(SeqCst) {
                    // SAFETY: the pass is open, so `job` is its closure, kept alive until
                    // this helper clears `running` below.
                    let job = unsafe { (*self.job.get()).expect("a pass publishes its job") };
                    unsafe { (*job)(k) };
                }
                self.running[k].0.store(0, SeqCst);
                since = Instant::now();
                spins = 0;
                continue;
            }
            if self.dismissed.load(Relaxed) {
                break;
            }
            std::hint::spin_loop();
            spins += 1;
            if spins.is_multiple_of(256) && since.elapsed() > IDLE {
                break;
            }
        }
        self.alive[k].0.store(false, SeqCst);
    }

    /// `out[b] = f(b, items[b])` for every item, each item moved into one call; the
    /// results are written straight into `out`'s buffer (reused from pass to pass).
    pub fn map<T: Send, R: Send>(
        self: &Arc<Self>,
        items: Vec<T>,
        weight: Option<&[usize]>,
        f: impl Fn(usize, T) -> R + Sync,
        out: &mut Vec<R>,
    ) {
        let n = items.len();
        // Same layout: this reuses the items' allocation.
        let mut items: Vec<MaybeUninit<T>> = items.into_iter().map(MaybeUninit::new).collect();
        out.clear();
        out.reserve(n);
        let src = Slots(items.as_mut_ptr());
        let dst = Slots(out.as_mut_ptr());
        let ran = self.run(n, weight, &|b| {
            // SAFETY: block `b` runs once; item `b` is read once and slot `b` (within
            // `out`'s capacity) written once.
            unsafe {
                let item = (*src.ptr(b)).assume_init_read();
                dst.ptr(b).write(f(b, item));
            }
        });
        assert_eq!(ran, n, "every block of a pass runs");
        // The items were all moved out (MaybeUninit drops nothing); every result is written.
        drop(items);
        // SAFETY: slots 0..n were all written above.
        unsafe { out.set_len(n) };
    }

    /// `out[i] = f(i)` for `i < n`, in blocks of `chunk` indices.
    pub fn collect<R: Send>(
        self: &Arc<Self>,
        n: usize,
        chunk: usize,
        f: impl Fn(usize) -> R + Sync,
        out: &mut Vec<R>,
    ) {
        // Nothing to fold: the block sums are zero-sized (no allocation, no writes).
        let mut none = Vec::new();
        self.collect_folded(n, chunk, (), |i| (f(i), ()), |_, _| (), out, &mut none);
    }

    /// `collect` that also folds: `f(i)` gives `(out[i], s)`, and `sums[b]` is the fold
    /// of block `b`'s `s` values in index order, from `zero`. Blocks are `chunk` indices
    /// whatever the thread count, so summing `sums` in order gives the same number on
    /// any number of threads.
    #[allow(clippy::too_many_arguments)]
    pub fn collect_folded<R: Send, S: Send + Copy + Sync>(
        self: &Arc<Self>,
        n: usize,
        chunk: usize,
        zero: S,
        f: impl Fn(usize) -> (R, S) + Sync,
        fold: impl Fn(S, S) -> S + Sync,
        out: &mut Vec<R>,
        sums: &mut Vec<S>,
    ) {
        let chunk = chunk.max(1);
        let blocks = n.div_ceil(chunk);
        out.clear();
        out.reserve(n);
        sums.clear();
        sums.reserve(blocks);
        let dst = Slots(out.as_mut_ptr());
        let sum_dst = Slots(sums.as_mut_ptr());
        let ran = self.run(blocks, None, &|b| {
            let mut acc = zero;
            for i in b * chunk..((b + 1) * chunk).min(n) {
                let (r, s) = f(i);
                acc = fold(acc, s);
                // SAFETY: within capacity; each index belongs to one block.
                unsafe { dst.ptr(i).write(r) };
            }
            // SAFETY: within capacity; block `b` runs once.
            unsafe { sum_dst.ptr(b).write(acc) };
        });
        assert_eq!(ran, blocks, "every block of a pass runs");
        // SAFETY: every index below `n` and every block below `blocks` was written.
        unsafe {
            out.set_len(n);
            sums.set_len(blocks);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pool(n: usize) -> rayon::ThreadPool {
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .unwrap()
    }

    #[test]
    fn every_block_runs_once_and_results_come_back_in_block_order() {
        for threads in [1, 2, 3] {
            pool(threads).install(|| {
                let team = Arc::new(Team::default());
                let mut out = Vec::new();
                for n in [0, 1, 2, 5, 17, 64] {
                    // Many passes back to back, as in a step loop.
                    for pass in 0..200 {
                        let items: Vec<Vec<usize>> = (0..n).map(|b| vec![b, pass]).collect();
                        let weight: Vec<usize> = (0..=n).map(|b| b * b).collect();
                        let w = (pass % 2 == 0).then_some(&weight[..]);
                        team.map(items, w, |b, v| (b, v[0] + 1000 * v[1]), &mut out);
                        let want: Vec<_> = (0..n).map(|b| (b, b + 1000 * pass)).collect();
                        assert_eq!(out, want, "{threads} threads, {n} blocks, pass {pass}");
                    }
                    let mut sq = Vec::new();
                    team.collect(n * 100 + 3, 7, |i| i * i, &mut sq);
                    assert!(sq.iter().enumerate().all(|(i, &x)| x == i * i));
                    assert_eq!(sq.len(), n * 100 + 3);
                    // Each block of 7 folds its own items in order; the block sums are
                    // those of the items, whatever thread ran the block.
                    let (mut cubes, mut sums) = (Vec::new(), Vec::new());
                    team.collect_folded(
                        n * 100 + 3,
                        7,
                        0usize,
                        |i| (i * i * i, i),
                        |a, b| a + b,
                        &mut cubes,
                        &mut sums,
                    );
                    assert!(cubes.iter().enumerate().all(|(i, &x)| x == i * i * i));
                    let want: Vec<usize> = (0..(n * 100 + 3).div_ceil(7))
                        .map(|b| (7 * b..(7 * b + 7).min(n * 100 + 3)).sum())
                        .collect();
                    assert_eq!(sums, want, "{threads} threads, {n}");
                }
            });
        }
    }

    #[test]
    fn a_pass_completes_when_no_helper_is_free() {
        // The pool's other thread is busy for the whole pass: the calling thread runs
        // every block itself instead of waiting for a helper.
        pool(2).install(|| {
            let team = Arc::new(Team::default());
            let (tx, rx) = std::sync::mpsc::channel::<()>();
            let busy = std::sync::Mutex::new(rx);
            rayon::scope(|s| {
                s.spawn(|_| {
                    let _ = busy.lock().unwrap().recv_timeout(Duration::from_secs(5));
                });
                // Let the other worker take the blocking job first.
                std::thread::sleep(Duration::from_millis(50));
                let mut out = Vec::new();
                let t0 = Instant::now();
                team.map((0..8).collect(), None, |b, x: usize| b + x, &mut out);
                assert_eq!(out, (0..8).map(|b| 2 * b).collect::<Vec<_>>());
                assert!(
                    t0.elapsed() < Duration::from_secs(4),
                    "the pass waited for a helper"
                );
                tx.send(()).unwrap();
            });
        });
    }
}
