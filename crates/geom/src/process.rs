//! Facts about the running process, for run reports and benchmarks, and the stop request a
//! long computation polls.

/// This process's peak resident memory in MiB (Linux `VmHWM`; NaN elsewhere).
pub fn peak_rss_mb() -> f64 {
    let s = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    s.lines()
        .find(|l| l.starts_with("VmHWM:"))
        .and_then(|l| l.split_whitespace().nth(1)?.parse::<f64>().ok())
        .map_or(f64::NAN, |kb| kb / 1024.0)
}

/// A request to stop a long computation (a signal, a viewer's Cancel button), polled between
/// its steps: a method's design checks it between its stages and rounds and returns its
/// `Cancelled` error. The default never asks.
#[derive(Clone, Default)]
pub struct Cancel(Option<std::sync::Arc<dyn Fn() -> bool + Send + Sync>>);

impl Cancel {
    /// Stop when `asked` says so.
    pub fn new(asked: impl Fn() -> bool + Send + Sync + 'static) -> Cancel {
        Cancel(Some(std::sync::Arc::new(asked)))
    }

    /// Has a stop been asked for?
    pub fn requested(&self) -> bool {
        self.0.as_ref().is_some_and(|asked| asked())
    }

    /// Whether it can ever ask (false for the default, which never does).
    pub fn can_ask(&self) -> bool {
        self.0.is_some()
    }

    /// Runs `work` on its own thread and waits for it, polling every 20 ms: `None` as soon as
    /// a stop is asked. For a call that cannot poll itself (a library's sparse factorisation,
    /// seconds long): the caller returns at once and the abandoned work finishes in the
    /// background, its result dropped. Without a cancel that can ask, `work` runs here.
    pub fn run_polled<T: Send + 'static>(
        &self,
        work: impl FnOnce() -> T + Send + 'static,
    ) -> Option<T> {
        if !self.can_ask() {
            return Some(work());
        }
        let (tx, rx) = std::sync::mpsc::channel();
        let worker = std::thread::spawn(move || {
            let _ = tx.send(work());
        });
        loop {
            match rx.recv_timeout(std::time::Duration::from_millis(20)) {
                Ok(t) => return Some(t),
                // The work panicked: the panic goes on here, as it would have inline.
                Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => match worker.join() {
                    Err(panic) => std::panic::resume_unwind(panic),
                    Ok(()) => unreachable!("the worker ended without sending"),
                },
                Err(std::sync::mpsc::RecvTimeoutError::Timeout) if self.requested() => {
                    return None;
                }
                Err(_) => {}
            }
        }
    }

    /// `told` (a design's progress line) behind the poll: each stage a design announces is a
    /// point where it stops, the announcement becoming the method's `cancelled` error.
    pub fn polled<'a, E>(
        &'a self,
        told: &'a dyn Fn(&str),
        cancelled: impl Fn() -> E + 'a,
    ) -> impl Fn(&str) -> Result<(), E> + 'a {
        move |stage| {
            if self.requested() {
                return Err(cancelled());
            }
            told(stage);
            Ok(())
        }
    }
}

/// Two cancels are equal when both never ask, or both poll the same thing.
impl PartialEq for Cancel {
    fn eq(&self, other: &Cancel) -> bool {
        match (&self.0, &other.0) {
            (None, None) => true,
            (Some(a), Some(b)) => std::sync::Arc::ptr_eq(a, b),
            _ => false,
        }
    }
}

impl std::fmt::Debug for Cancel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(if self.0.is_some() {
            "Cancel(polled)"
        } else {
            "Cancel(never)"
        })
    }
}
