//! Progress of the long steps before training (demonstrations, skills pretraining): a bar
//! on a terminal, and on every output a line when a phase begins and, where no bar shows
//! (a log, a pipe, CI), a line every [`LINE_EVERY`] with the phase's ETA.

use std::sync::Mutex;
use std::time::{Duration, Instant};

use indicatif::{ProgressBar, ProgressStyle};

/// How often a phase's line repeats where no bar is drawn.
pub const LINE_EVERY: Duration = Duration::from_secs(15);

/// The seconds left of a phase at `done` of `total` after `elapsed`: its rate so far
/// carried to the end (None before the first step).
pub fn eta(done: u64, total: u64, elapsed: Duration) -> Option<Duration> {
    (done > 0).then(|| elapsed.mul_f64(total.saturating_sub(done) as f64 / done as f64))
}

struct Phase {
    name: String,
    started: Instant,
    last_line: Instant,
}

/// A bar and its phase lines; shared by reference between threads.
pub struct Progress {
    what: &'static str,
    bar: ProgressBar,
    started: Instant,
    phase: Mutex<Option<Phase>>,
}

impl Progress {
    /// Progress of `what` (the lines' prefix: `pretrain`, `demos`).
    pub fn new(what: &'static str) -> Self {
        let bar = ProgressBar::new(1);
        bar.set_style(
            ProgressStyle::with_template("{msg:>28} {pos}/{len} [{bar:30}] {elapsed_precise} eta {eta}")
                .expect("template")
                .progress_chars("=> "),
        );
        Self { what, bar, started: Instant::now(), phase: Mutex::new(None) }
    }

    /// At `step` of `total` in `phase` (with its loss, where it has one): a new phase gets
    /// its line, and without a bar the phase's line repeats every [`LINE_EVERY`]. A `total`
    /// of 0 is a phase without steps of its own (the expert's episodes): its name only.
    pub fn update(&self, phase: &str, step: u64, total: u64, loss: Option<f64>) {
        let mut current = self.phase.lock().expect("progress lock");
        self.step(&mut current, phase, step, total, loss);
    }

    /// One more step of the current phase (a worker's episode done), counted under the
    /// lock, so workers' threads finishing at once each count.
    pub fn inc(&self) {
        let mut current = self.phase.lock().expect("progress lock");
        let phase = current.as_ref().map(|p| p.name.clone()).unwrap_or_default();
        let (step, total) = (self.bar.position() + 1, self.bar.length().unwrap_or(0));
        self.step(&mut current, &phase, step, total, None);
    }

    /// [`Progress::update`] under its lock.
    fn step(&self, current: &mut Option<Phase>, phase: &str, step: u64, total: u64, loss: Option<f64>) {
        let now = Instant::now();
        let new_phase = current.as_ref().is_none_or(|p| p.name != phase);
        if new_phase {
            *current = Some(Phase { name: phase.to_string(), started: now, last_line: now });
            if total == 0 {
                self.bar.set_message(phase.to_string());
                self.line(phase);
                return;
            }
            self.bar.set_length(total);
        }
        self.bar.set_position(step);
        self.bar.set_message(match loss {
            Some(loss) => format!("{phase} loss {loss:.4}"),
            None => phase.to_string(),
        });
        let current = current.as_mut().expect("set above");
        if new_phase || (self.bar.is_hidden() && now - current.last_line >= LINE_EVERY) {
            current.last_line = now;
            // An ETA from under a second of the phase says nothing.
            let elapsed = now - current.started;
            let eta = eta(step, total, elapsed)
                .filter(|_| elapsed >= Duration::from_secs(1))
                .map_or_else(String::new, |left| format!(", eta {:.0} s", left.as_secs_f64()));
            let loss = loss.map_or_else(String::new, |loss| format!(", loss {loss:.4}"));
            self.line(&format!("{phase}: {step}/{total}{loss}{eta}"));
        }
    }

    /// A line of its own, with the seconds since the start, above the bar where one shows.
    pub fn line(&self, text: &str) {
        let line = format!("{} [{:>5.0} s] {text}", self.what, self.started.elapsed().as_secs_f64());
        if self.bar.is_hidden() { eprintln!("{line}") } else { self.bar.println(line) }
    }

    pub fn finish(&self) {
        self.bar.finish_and_clear();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_eta_carries_the_rate_so_far_to_the_end() {
        assert_eq!(eta(0, 100, Duration::from_secs(5)), None);
        assert_eq!(eta(25, 100, Duration::from_secs(10)), Some(Duration::from_secs(30)));
        assert_eq!(eta(100, 100, Duration::from_secs(10)), Some(Duration::ZERO));
    }

    #[test]
    fn steps_counted_by_several_threads_at_once_are_each_counted() {
        let progress = Progress::new("test");
        progress.update("episodes", 0, 8000, None);
        std::thread::scope(|scope| {
            for _ in 0..8 {
                scope.spawn(|| (0..1000).for_each(|_| progress.inc()));
            }
        });
        assert_eq!(progress.bar.position(), 8000);
    }
}
