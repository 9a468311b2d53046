//! An error chain as the one message a user sees: the CLI prints it after
//! `error: `, the Python package raises it, so both say the same thing.

/// The error and its causes, `: `-separated, leaving out a cause whose text
/// the message already holds (errors that print their source, like the
/// readers' `cannot open …: <OS error>` or tonic's transport errors, would
/// otherwise repeat it).
pub fn chain_once(e: &anyhow::Error) -> String {
    let mut out = String::new();
    for cause in e.chain() {
        let text = cause.to_string();
        if out.contains(&text) {
            continue;
        }
        if !out.is_empty() {
            out.push_str(": ");
        }
        out.push_str(&text);
    }
    out
}
