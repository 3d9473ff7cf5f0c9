//! The `gestadapt` command line: parses arguments, starts logging, runs one
//! subcommand and maps its outcome to an exit code (the README's exit codes: 0 success,
//! 2 usage or configuration error, 1 any other failure).

mod cli;

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    // Rust ignores SIGPIPE, which turns a closed stdout (`| head`) into a
    // panic in `println!`; like other command-line tools, end quietly.
    #[cfg(unix)]
    // SAFETY: called first in main, before any thread starts; SIG_DFL is a
    // valid disposition for SIGPIPE.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    let args = cli::Cli::parse();
    env_logger::Builder::new()
        .filter_level(args.log_level())
        .format_timestamp(None)
        .target(env_logger::Target::Stderr)
        .init();
    match cli::run(args) {
        Ok(code) => code,
        Err(err) => {
            // Library errors already name their cause in their message; print
            // each layer of the chain once.
            let mut message = String::new();
            for layer in err.chain().map(|e| e.to_string()) {
                if !message.contains(&layer) {
                    if !message.is_empty() {
                        message.push_str(": ");
                    }
                    message.push_str(&layer);
                }
            }
            eprintln!("error: {message}");
            ExitCode::from(cli::exit_code(&err))
        }
    }
}
