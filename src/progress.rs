//! Progress reporting of long library calls (plans over many pairs, sweeps): an optional
//! observer called with `(done, total)` as units of work complete, from any thread.

use std::sync::Arc;

/// An optional progress observer, cheap to clone and shared across threads. The default
/// reports nothing. Two observers compare equal (progress never changes a result).
#[derive(Clone, Default)]
pub struct Progress(Option<Arc<dyn Fn(usize, usize) + Send + Sync>>);

impl Progress {
    /// An observer calling `f(done, total)` after each completed unit of work.
    pub fn new(f: impl Fn(usize, usize) + Send + Sync + 'static) -> Progress {
        Progress(Some(Arc::new(f)))
    }

    /// Report that `done` of `total` units are complete.
    pub fn report(&self, done: usize, total: usize) {
        if let Some(f) = &self.0 {
            f(done, total);
        }
    }
}

impl std::fmt::Debug for Progress {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(if self.0.is_some() { "Progress(observer)" } else { "Progress(none)" })
    }
}

impl PartialEq for Progress {
    fn eq(&self, _: &Self) -> bool {
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::{AtomicUsize, Ordering};

    #[test]
    fn reports_reach_the_observer() {
        let seen = Arc::new(AtomicUsize::new(0));
        let s = seen.clone();
        let p = Progress::new(move |d, t| {
            assert!(d <= t);
            s.fetch_add(d, Ordering::Relaxed);
        });
        p.clone().report(1, 3);
        p.report(2, 3);
        Progress::default().report(5, 5);
        assert_eq!(seen.load(Ordering::Relaxed), 3);
    }
}
