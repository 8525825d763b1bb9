//! What long steps show on the terminal: a progress bar and notes above it (hidden, and plain
//! lines instead, when stderr is not a terminal), and the machine they ran on.

use std::io::IsTerminal;

use indicatif::{ProgressBar, ProgressStyle};

/// The CPU's model name, for the plots and tables.
pub fn cpu_model() -> String {
    std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split_once(':'))
                .map(|(_, v)| v.trim().to_string())
        })
        .unwrap_or_else(|| "unknown CPU".into())
}

/// A bar on stderr counting `total` `unit`s, or a hidden one when stderr is not a terminal
/// (logs and pipes get no control sequences).
pub fn progress(total: u64, unit: &str) -> ProgressBar {
    if !std::io::stderr().is_terminal() {
        return ProgressBar::hidden();
    }
    let pb = ProgressBar::new(total);
    let template = format!("{{elapsed_precise}} [{{bar:30}}] {{pos}}/{{len}} {unit}  {{msg}}");
    pb.set_style(
        ProgressStyle::with_template(&template)
            .expect("valid template")
            .progress_chars("=> "),
    );
    pb
}

/// Prints to stderr above the bar, or plainly when there is none.
pub fn note(pb: &ProgressBar, msg: String) {
    if pb.is_hidden() {
        eprintln!("rtanim bench: {msg}");
    } else {
        pb.println(msg);
    }
}
