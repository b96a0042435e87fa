//! The `polfuse` command line: recordings in, polarization out. See `polfuse --help`.

use clap::Parser;

fn main() -> std::process::ExitCode {
    let cli = polfuse::cli::Cli::parse();
    polfuse::cli::init_logging(cli.verbose);
    match polfuse::cli::run(cli) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
