//! The progress line on stderr (simulated time and an ETA) of `overtop run` and `overtop validate`.

use super::*;

/// Progress on stderr when it is a terminal: simulated time and an ETA.
pub(crate) struct Progress {
    end_time: f64,
    started: std::time::Instant,
    last: std::time::Instant,
    enabled: bool,
}

impl Progress {
    pub(crate) fn new(end_time: f64, quiet: bool) -> Self {
        let now = std::time::Instant::now();
        Self {
            end_time,
            started: now,
            last: now,
            enabled: !quiet && std::io::stderr().is_terminal(),
        }
    }

    pub(crate) fn update(&mut self, t: f64) {
        if !self.enabled || self.last.elapsed().as_millis() < 200 {
            return;
        }
        self.last = std::time::Instant::now();
        let fraction = (t / self.end_time).clamp(0.0, 1.0);
        let elapsed = self.started.elapsed().as_secs_f64();
        let eta = if fraction > 0.0 {
            elapsed * (1.0 - fraction) / fraction
        } else {
            f64::NAN
        };
        let filled = (fraction * 30.0) as usize;
        eprint!(
            "\r[{}{}] t = {t:.3} / {:.3} s  {:>5.1} %  ETA {eta:.0} s ",
            "#".repeat(filled),
            " ".repeat(30 - filled),
            self.end_time,
            100.0 * fraction
        );
        let _ = std::io::stderr().flush();
    }

    pub(crate) fn finish(&self) {
        if self.enabled {
            eprintln!();
        }
    }
}
