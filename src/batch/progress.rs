//! Progress of a batch: an indicatif bar on a terminal, a plain line every few seconds otherwise
//! (logs of a cluster job stay readable).
use indicatif::{ProgressBar, ProgressStyle};
use std::time::{Duration, Instant};

pub struct Progress {
    bar: Option<ProgressBar>,
    total: usize,
    done: usize,
    start: Instant,
    last_line: Instant,
}

const LINE_EVERY: Duration = Duration::from_secs(5);

impl Progress {
    pub fn new(total: usize, bar: bool) -> Progress {
        let bar = bar.then(|| {
            let b = ProgressBar::new(total as u64);
            b.set_style(
                ProgressStyle::with_template(
                    "{bar:40} {pos}/{len} pairs  {per_sec}  ETA {eta}  {msg}",
                )
                .unwrap_or_else(|_| ProgressStyle::default_bar()),
            );
            b
        });
        Progress {
            bar,
            total,
            done: 0,
            start: Instant::now(),
            last_line: Instant::now(),
        }
    }

    fn line(&self, failed: usize) -> String {
        let secs = self.start.elapsed().as_secs_f64().max(1e-9);
        let rate = self.done as f64 / secs;
        let eta = if rate > 0.0 {
            (self.total - self.done) as f64 / rate
        } else {
            f64::NAN
        };
        format!(
            "batch: {}/{} pairs, {rate:.2} pairs/s, ETA {eta:.0} s, {failed} failed",
            self.done, self.total
        )
    }

    pub fn tick(&mut self, failed: usize) {
        self.done += 1;
        match &self.bar {
            Some(b) => {
                b.set_position(self.done as u64);
                if failed > 0 {
                    b.set_message(format!("{failed} failed"));
                }
            }
            None => {
                if self.last_line.elapsed() >= LINE_EVERY {
                    self.last_line = Instant::now();
                    eprintln!("{}", self.line(failed));
                }
            }
        }
    }

    pub fn finish(&mut self, failed: usize) {
        if let Some(b) = &self.bar {
            b.finish_and_clear();
        }
        eprintln!("{}", self.line(failed));
    }
}
