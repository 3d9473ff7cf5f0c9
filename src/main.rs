//! The `gestadapt` command line: parses arguments, starts logging, runs one
//! subcommand and maps its outcome to an exit code (`DESIGN.md`: 0 success,
//! 2 usage or configuration error, 1 any other failure).

mod cli;

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    let args = cli::Cli::parse();
    env_logger::Builder::new()
        .filter_level(args.log_level())
        .format_timestamp(None)
        .target(env_logger::Target::Stderr)
        .init();
    match cli::run(args) {
        Ok(code) => code,
        Err(err) => {
            eprintln!("error: {err:#}");
            ExitCode::from(cli::exit_code(&err))
        }
    }
}
