use clap::Parser;

fn main() -> std::process::ExitCode {
    let cli = btf::cli::Cli::parse();
    let filter = tracing_subscriber::EnvFilter::try_from_env("BTF_LOG")
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(if cli.verbose { "info" } else { "warn" }));
    // Colour only on a terminal: logs piped to a file or `docker logs`
    // carry no escape codes (NO_COLOR turns it off on a terminal too).
    use std::io::IsTerminal;
    let ansi = std::io::stderr().is_terminal() && std::env::var_os("NO_COLOR").is_none();
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(ansi)
        .init();
    let result = btf::commands::run(cli);
    btf::commands::write_peak_rss_if_asked();
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", btfeval::errors::chain_once(&e));
            std::process::ExitCode::FAILURE
        }
    }
}
