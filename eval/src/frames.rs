//! The evaluations' thread pool: one renderer and tracker per thread, results in frame order.

/// Run `frame(state, k)` for every `k` in `0..frames` over `jobs` threads, each thread with
/// its own state made by `init` (a renderer and a tracker: neither is shared between
/// threads); `on_frame` gets the count done after each frame. The results in frame order, or
/// the first error.
pub fn over_frames<S, T: Send>(
    frames: usize,
    jobs: usize,
    init: &(dyn Fn() -> anyhow::Result<S> + Sync),
    frame: &(dyn Fn(&mut S, usize) -> anyhow::Result<T> + Sync),
    on_frame: &(dyn Fn(usize) + Sync),
) -> anyhow::Result<Vec<T>> {
    use std::sync::Mutex;
    use std::sync::atomic::{AtomicUsize, Ordering};
    let (next, done) = (AtomicUsize::new(0), AtomicUsize::new(0));
    let results: Mutex<Vec<(usize, T)>> = Mutex::new(Vec::with_capacity(frames));
    let first_error: Mutex<Option<anyhow::Error>> = Mutex::new(None);
    std::thread::scope(|scope| {
        for _ in 0..jobs.max(1) {
            scope.spawn(|| {
                let work = || -> anyhow::Result<()> {
                    let mut state = init()?;
                    loop {
                        let k = next.fetch_add(1, Ordering::SeqCst);
                        if k >= frames || first_error.lock().is_ok_and(|e| e.is_some()) {
                            return Ok(());
                        }
                        let out = frame(&mut state, k)?;
                        results
                            .lock()
                            .unwrap_or_else(|p| p.into_inner())
                            .push((k, out));
                        on_frame(done.fetch_add(1, Ordering::SeqCst) + 1);
                    }
                };
                if let Err(e) = work() {
                    first_error
                        .lock()
                        .unwrap_or_else(|p| p.into_inner())
                        .get_or_insert(e);
                }
            });
        }
    });
    if let Some(e) = first_error.into_inner().unwrap_or_else(|p| p.into_inner()) {
        return Err(e);
    }
    let mut results = results.into_inner().unwrap_or_else(|p| p.into_inner());
    results.sort_by_key(|r| r.0);
    Ok(results.into_iter().map(|r| r.1).collect())
}
