//! Progress of long commands (evaluations, tables) on a terminal: a bar with the trials done,
//! the elapsed time and an estimate of what is left; nothing when stderr is not a terminal, so
//! logs and CI output stay plain.

use indicatif::{ProgressBar, ProgressStyle};
use std::io::IsTerminal;

/// A bar over `total` trials of which `done` are finished (resumed), labelled `label`; hidden
/// unless stderr is a terminal.
pub fn trials_bar(total: usize, done: usize, label: &str) -> ProgressBar {
    if !std::io::stderr().is_terminal() {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::new(total as u64);
    bar.set_style(
        ProgressStyle::with_template(
            "{prefix} [{bar:30}] {pos}/{len} trials, {elapsed} elapsed, ETA {eta} {msg}",
        )
        .expect("a valid template")
        .progress_chars("=> "),
    );
    bar.set_prefix(label.to_string());
    bar.set_position(done as u64);
    bar
}
