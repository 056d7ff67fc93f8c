//! Sweep progress on stderr (CONTRACT.md "Commands"): an indicatif bar on a terminal (done,
//! failed and skipped runs, rate, ETA); plain `n of N runs (x %)` lines otherwise, at most every
//! 5 s or 10 %, so cluster logs stay readable; nothing with `--quiet`.

use std::io::IsTerminal;
use std::time::{Duration, Instant};

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

/// How often a plain progress line is printed at most (unless another 10 % is done).
const PLAIN_EVERY: Duration = Duration::from_secs(5);

enum Kind {
    Bar(ProgressBar),
    Plain { last: Instant, last_decile: u64 },
    Quiet,
}

/// Progress of one sweep process.
pub struct Progress {
    kind: Kind,
    total: u64,
    skipped: u64,
    done: u64,
    failed: u64,
    start: Instant,
}

impl Progress {
    /// `total` runs to execute now, `skipped` already in DIR. A bar when stderr is a terminal.
    pub fn new(total: u64, skipped: u64, quiet: bool) -> Self {
        let kind = if quiet {
            Kind::Quiet
        } else if std::io::stderr().is_terminal() {
            let bar = ProgressBar::with_draw_target(Some(total), ProgressDrawTarget::stderr());
            let style = ProgressStyle::with_template(
                "{bar:30.cyan/blue} {pos}/{len} runs ({percent}%)  {msg}  ETA {eta}",
            )
            .unwrap_or_else(|_| ProgressStyle::default_bar());
            bar.set_style(style);
            bar.enable_steady_tick(Duration::from_millis(250));
            Kind::Bar(bar)
        } else {
            Kind::Plain {
                last: Instant::now(),
                last_decile: 0,
            }
        };
        let p = Progress {
            kind,
            total,
            skipped,
            done: 0,
            failed: 0,
            start: Instant::now(),
        };
        p.update_message();
        p
    }

    fn update_message(&self) {
        if let Kind::Bar(b) = &self.kind {
            b.set_message(format!(
                "ok {} · failed {} · skipped {} · {:.1} runs/s",
                self.done - self.failed,
                self.failed,
                self.skipped,
                self.rate()
            ));
        }
    }

    /// Runs per second so far.
    pub fn rate(&self) -> f64 {
        let t = self.start.elapsed().as_secs_f64();
        if t > 0.0 { self.done as f64 / t } else { 0.0 }
    }

    /// One run finished.
    pub fn run_done(&mut self, ok: bool) {
        self.done += 1;
        if !ok {
            self.failed += 1;
        }
        let (done, total, failed) = (self.done, self.total, self.failed);
        let rate = self.rate();
        match &mut self.kind {
            Kind::Bar(b) => {
                b.inc(1);
                self.update_message();
            }
            Kind::Plain { last, last_decile } => {
                let decile = (done * 10).checked_div(total).unwrap_or(10);
                if last.elapsed() >= PLAIN_EVERY || decile > *last_decile || done == total {
                    *last = Instant::now();
                    *last_decile = decile;
                    let pct = if total > 0 {
                        100.0 * done as f64 / total as f64
                    } else {
                        100.0
                    };
                    let eta = if rate > 0.0 {
                        format_duration((total - done) as f64 / rate)
                    } else {
                        "-".into()
                    };
                    eprintln!(
                        "{done} of {total} runs ({pct:.0} %), {failed} failed, {rate:.1} runs/s, \
                         ETA {eta}"
                    );
                }
            }
            Kind::Quiet => {}
        }
    }

    /// A message above the bar (or a plain line); nothing when quiet.
    pub fn note(&self, msg: &str) {
        match &self.kind {
            Kind::Bar(b) => b.println(msg),
            Kind::Plain { .. } => eprintln!("{msg}"),
            Kind::Quiet => {}
        }
    }

    /// Removes the bar (the summary line follows).
    pub fn finish(&self) {
        if let Kind::Bar(b) = &self.kind {
            b.finish_and_clear();
        }
    }
}

/// `1h02m`, `3m05s`, `12s`.
pub fn format_duration(s: f64) -> String {
    if !s.is_finite() {
        return "-".into();
    }
    let s = s.round() as u64;
    if s >= 3600 {
        format!("{}h{:02}m", s / 3600, s / 60 % 60)
    } else if s >= 60 {
        format!("{}m{:02}s", s / 60, s % 60)
    } else {
        format!("{s}s")
    }
}
