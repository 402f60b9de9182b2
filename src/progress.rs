//! Progress bars (indicatif) for long runs: drawn on stderr when it is a terminal, hidden
//! otherwise or with `--quiet`.

use std::sync::atomic::{AtomicBool, Ordering};

use indicatif::{ProgressBar, ProgressStyle};

static QUIET: AtomicBool = AtomicBool::new(false);
static IN_SWEEP: AtomicBool = AtomicBool::new(false);

/// While a sweep runs its cases in parallel, only the sweep's bar is drawn.
pub fn set_in_sweep(active: bool) {
    IN_SWEEP.store(active, Ordering::Relaxed);
}

/// Hides every progress bar from now on (`--quiet`).
pub fn set_quiet(quiet: bool) {
    QUIET.store(quiet, Ordering::Relaxed);
}

/// Whether bars are hidden by `--quiet`.
pub fn is_quiet() -> bool {
    QUIET.load(Ordering::Relaxed)
}

/// A bar over `len` items (hidden when quiet; indicatif hides it when stderr is no terminal).
pub fn bar(len: u64, message: &str) -> ProgressBar {
    if is_quiet() {
        return ProgressBar::hidden();
    }
    let pb = ProgressBar::new(len);
    if let Ok(style) = ProgressStyle::with_template(
        "{msg:30} [{bar:30}] {pos}/{len} {elapsed_precise} (eta {eta})",
    ) {
        pb.set_style(style.progress_chars("=> "));
    }
    pb.set_message(message.to_string());
    pb
}

/// A spinner for work of unknown length; `set_message` tells the stage.
pub fn spinner(message: &str) -> ProgressBar {
    log::debug!("{message}");
    if is_quiet() || IN_SWEEP.load(Ordering::Relaxed) {
        return ProgressBar::hidden();
    }
    let pb = ProgressBar::new_spinner();
    if let Ok(style) = ProgressStyle::with_template("{spinner} {msg} {elapsed_precise}") {
        pb.set_style(style);
    }
    pb.enable_steady_tick(std::time::Duration::from_millis(200));
    pb.set_message(message.to_string());
    pb
}

/// Sets the stage of a spinner (and logs it at debug level).
pub fn stage(pb: &ProgressBar, message: &str) {
    log::debug!("{message}");
    pb.set_message(message.to_string());
}
