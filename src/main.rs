//! The `kata` binary: parse the command line, run, print errors once.

use std::process::ExitCode;

fn main() -> ExitCode {
    match kata::cli::run() {
        Ok(code) => code,
        Err(err) => {
            eprintln!("kata: error: {err:#}");
            ExitCode::FAILURE
        }
    }
}
