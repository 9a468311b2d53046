//! Progress bars shared by the subcommands and the cluster client.

/// A progress bar on stderr (hidden when stderr is not a terminal).
pub fn progress_bar() -> indicatif::ProgressBar {
    indicatif::ProgressBar::new(0)
}

/// A bar over the images a command writes (hidden when stderr is not a
/// terminal): count, rate and time left. The image callback of
/// `btfio::write_btf` advances it, once per image encoded.
pub fn images_bar(total: usize, what: &str) -> indicatif::ProgressBar {
    counting_bar(total, what, "images")
}

/// A bar over `total` things of `unit` (hidden off a terminal).
pub fn counting_bar(total: usize, what: &str, unit: &str) -> indicatif::ProgressBar {
    let bar = indicatif::ProgressBar::new(total as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template(&format!(
            "{{msg}} [{{bar:30}}] {{pos}}/{{len}} {unit}, {{rate}}, {{elapsed}} (eta {{eta}})"
        ))
        .expect("valid template")
        .with_key("rate", |s: &indicatif::ProgressState, w: &mut dyn std::fmt::Write| {
            let _ = write!(w, "{:.0}/s", s.per_sec());
        })
        .progress_chars("=> "),
    );
    bar.set_message(what.to_string());
    bar
}
