//! The commands' progress bars: drawn on a terminal, hidden otherwise (logs and CI get the
//! commands' own lines instead).

use std::io::IsTerminal;

/// A bar of `len` steps with an indicatif `template`; hidden when stderr is not a terminal.
pub fn bar(len: u64, template: &str) -> indicatif::ProgressBar {
    if !std::io::stderr().is_terminal() {
        return indicatif::ProgressBar::hidden();
    }
    let bar = indicatif::ProgressBar::new(len);
    if let Ok(style) = indicatif::ProgressStyle::with_template(template) {
        bar.set_style(style);
    }
    bar
}
