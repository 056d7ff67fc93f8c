//! The `formation` binary: parse → run → exit status (CONTRACT.md "Commands"). Everything else
//! lives in `experiments::cli`.

use std::process::ExitCode;

use clap::Parser;
use experiments::cli::{self, Cli};

fn main() -> ExitCode {
    // clap exits with 2 on bad usage (0 for --help / --version).
    let args = Cli::parse();
    match cli::run(args) {
        Ok(code) => ExitCode::from(code),
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(e.exit_code())
        }
    }
}
