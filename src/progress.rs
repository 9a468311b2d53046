//! Progress bars shared by the subcommands and the cluster client.

/// A progress bar on stderr (hidden when stderr is not a terminal).
pub fn progress_bar() -> indicatif::ProgressBar {
    indicatif::ProgressBar::new(0)
}
