//! Splitting work over the worker threads (rayon with the `parallel` feature, the calling thread
//! without it): part counts and bounds, parallel maps and counts. Results never depend on how
//! many threads ran.

use std::cell::Cell;

thread_local! {
    /// Set while a call runs with [`crate::Threads::Calling`].
    static CALLING_THREAD_ONLY: Cell<bool> = const { Cell::new(false) };
}

/// Whether steps may hand work to worker threads: with the `parallel` feature, unless this call
/// runs on the calling thread only ([`on_calling_thread`]).
#[inline]
pub(crate) fn workers_allowed() -> bool {
    cfg!(feature = "parallel") && !CALLING_THREAD_ONLY.with(Cell::get)
}

/// Runs `work` with every step on this thread: no worker thread is started or woken. Nothing
/// inside hands work to a pool, so the flag (thread-local) is seen by all of it.
pub(crate) fn on_calling_thread<R>(work: impl FnOnce() -> R) -> R {
    /// Restores the flag as it was, also when `work` unwinds.
    struct Restore(bool);
    impl Drop for Restore {
        fn drop(&mut self) {
            CALLING_THREAD_ONLY.with(|flag| flag.set(self.0));
        }
    }
    let _restore = Restore(CALLING_THREAD_ONLY.with(|flag| flag.replace(true)));
    work()
}

/// `a` and `b` at once, on two worker threads (rayon's `join`) when the steps may use them
/// ([`workers_allowed`]), else one after the other. Work either hands to the pool inside runs
/// on whichever workers are free.
pub(crate) fn join<A: Send, B: Send>(
    a: impl FnOnce() -> A + Send,
    b: impl FnOnce() -> B + Send,
) -> (A, B) {
    #[cfg(feature = "parallel")]
    if workers_allowed() {
        return rayon::join(a, b);
    }
    (a(), b())
}

/// Below this many items a step runs on the calling thread: handing it to the worker threads
/// (a wake-up and a wait, tens of microseconds) costs more than the work. Results do not depend
/// on it.
#[cfg(feature = "parallel")]
pub(crate) const SERIAL_BELOW: usize = 4096;

/// Whether `test` holds for every item: a branch-free fold (it vectorises) over chunks, in
/// parallel with the `parallel` feature.
pub(crate) fn all_of<T: Sync>(items: &[T], test: impl Fn(&T) -> bool + Sync) -> bool {
    let chunk = |part: &[T]| part.iter().fold(true, |ok, item| ok & test(item));
    #[cfg(feature = "parallel")]
    if items.len() >= SERIAL_BELOW && workers_allowed() {
        use rayon::prelude::*;
        return items.par_chunks(1 << 16).all(chunk);
    }
    chunk(items)
}

/// How many items pass `test` (in parallel with the `parallel` feature).
pub(crate) fn count_where<T: Sync>(items: &[T], test: impl Fn(&T) -> bool + Sync) -> usize {
    count_indices(items.len(), |i| test(&items[i]))
}

/// How many of `0..n` pass `first` and how many pass `second`, in one pass (in parallel with
/// the `parallel` feature).
pub(crate) fn count_both(
    n: usize,
    first: impl Fn(usize) -> bool + Sync + Send,
    second: impl Fn(usize) -> bool + Sync + Send,
) -> (usize, usize) {
    let counts = |i: usize| (usize::from(first(i)), usize::from(second(i)));
    let add = |a: (usize, usize), b: (usize, usize)| (a.0 + b.0, a.1 + b.1);
    #[cfg(feature = "parallel")]
    if n >= SERIAL_BELOW && workers_allowed() {
        use rayon::prelude::*;
        return (0..n)
            .into_par_iter()
            .with_min_len(SERIAL_BELOW)
            .map(counts)
            .reduce(|| (0, 0), add);
    }
    (0..n).map(counts).fold((0, 0), add)
}

/// How many of `0..n` pass `test` (in parallel with the `parallel` feature).
pub(crate) fn count_indices(n: usize, test: impl Fn(usize) -> bool + Sync + Send) -> usize {
    #[cfg(feature = "parallel")]
    if n >= SERIAL_BELOW && workers_allowed() {
        use rayon::prelude::*;
        return (0..n)
            .into_par_iter()
            .with_min_len(SERIAL_BELOW)
            .filter(|&i| test(i))
            .count();
    }
    (0..n).filter(|&i| test(i)).count()
}

/// Writes zeros over `items`, which are zero already: a large zeroed vector's pages are only
/// reserved, and the first access to each maps it. A page first *read* maps the shared zero
/// page and the write that follows faults again (a copy, and with several threads a TLB
/// shootdown on every core); a page first written faults once. Called by the part that then
/// adds into `items`, so the faults are taken in parallel.
pub(crate) fn write_zeros<T: bytemuck::Zeroable>(items: &mut [T]) {
    items.fill_with(T::zeroed);
}

/// How many vertex ranges a scan over all `corners` uses: one per worker thread, one for a
/// small mesh.
pub(crate) fn parts(corners: usize) -> usize {
    #[cfg(feature = "parallel")]
    if corners >= SERIAL_BELOW && workers_allowed() {
        return rayon::current_num_threads().clamp(1, 8);
    }
    let _ = corners;
    1
}

/// The bounds of `parts` near-equal ranges of `0..count`: part `k` is `bounds[k]..bounds[k + 1]`.
pub(crate) fn part_bounds(count: usize, parts: usize) -> Vec<usize> {
    (0..=parts).map(|k| count * k / parts).collect()
}

/// `(0..n).map(f)` collected in order: across rayon's threads with the `parallel` feature
/// (from [`SERIAL_BELOW`] items), serially otherwise. Each element depends only on its index,
/// so the result is the same.
pub(crate) fn map_indices<T: Send>(n: usize, f: impl Fn(usize) -> T + Sync + Send) -> Vec<T> {
    #[cfg(feature = "parallel")]
    if n >= SERIAL_BELOW && workers_allowed() {
        use rayon::prelude::*;
        return (0..n)
            .into_par_iter()
            .with_min_len(SERIAL_BELOW)
            .map(f)
            .collect();
    }
    (0..n).map(f).collect()
}

/// `n` items written block by block: `fill(start, items)` writes items `start..start +
/// items.len()`, in blocks of `block` items (across rayon's threads with the `parallel` feature,
/// from [`SERIAL_BELOW`] items). The vector starts zeroed, so each page is first touched by the
/// thread that writes it.
pub(crate) fn fill_blocks<T: Send + bytemuck::Zeroable>(
    n: usize,
    block: usize,
    fill: impl Fn(usize, &mut [T]) + Sync + Send,
) -> Vec<T> {
    let mut items: Vec<T> = bytemuck::zeroed_vec(n);
    #[cfg(feature = "parallel")]
    if n >= SERIAL_BELOW && workers_allowed() {
        use rayon::prelude::*;
        items
            .par_chunks_mut(block)
            .enumerate()
            .for_each(|(k, chunk)| fill(k * block, chunk));
        return items;
    }
    items
        .chunks_mut(block)
        .enumerate()
        .for_each(|(k, chunk)| fill(k * block, chunk));
    items
}

/// Runs `work(k, items)` on each part `k` of `items`, from `bounds[k]` to `bounds[k + 1]` (in
/// parallel with the `parallel` feature); the results in part order.
pub(crate) fn for_each_part<T: Send, R: Send>(
    items: &mut [T],
    bounds: &[usize],
    work: impl Fn(usize, &mut [T]) -> R + Sync,
) -> Vec<R> {
    let mut pieces = Vec::with_capacity(bounds.len());
    let mut rest = items;
    for pair in bounds.windows(2) {
        let (piece, tail) = rest.split_at_mut(pair[1] - pair[0]);
        pieces.push((pieces.len(), piece));
        rest = tail;
    }
    #[cfg(feature = "parallel")]
    if pieces.len() > 1 && workers_allowed() {
        use rayon::prelude::*;
        return pieces
            .into_par_iter()
            .map(|(part, piece)| work(part, piece))
            .collect();
    }
    pieces
        .into_iter()
        .map(|(part, piece)| work(part, piece))
        .collect()
}
