//! `dafc` commands: `list`, `export`, `inspect`, `run`, `eval`, `check`, `bench`, `optimize`.
//!
//! Every failure is reported as `error: ...` with its causes on stderr and exit code 1 (2 for a
//! usage error, from clap): never a panic.

mod args;
mod bench;
mod check;
mod disparity;
mod eval;
mod export;
mod image;
mod inspect;
mod list;
mod optimize;
mod run;
mod stereo;
mod stereo_session;
mod synthetic;

use clap::Parser;

/// Run the CLI with the process arguments; returns the exit code.
pub fn main() -> i32 {
    let cli = args::Cli::parse();
    let result = match cli.command {
        args::Command::List => list::run(),
        args::Command::Export(a) => export::run(a),
        args::Command::Inspect(a) => inspect::run(a),
        args::Command::Run(a) => run::run(a),
        args::Command::Eval(a) => eval::run(a),
        args::Command::Check(a) => check::run(a),
        args::Command::Bench(a) => bench::run(a),
        args::Command::Optimize(a) => optimize::run(a),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e}");
            for cause in e.chain().skip(1) {
                eprintln!("  caused by: {cause}");
            }
            1
        }
    }
}
