//! The `ascdams` command line: parses arguments and calls the library.

use anyhow::Result;
use ascdams::{Catalogue, check};
use clap::{Parser, Subcommand};
use std::io::IsTerminal;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

/// SLAM LiDAR surveys of debris-flow gullies: corrected maps, cross sections,
/// DEMs and multi-temporal change reports.
#[derive(Parser)]
#[command(name = "ascdams", version, about)]
struct Cli {
    /// No progress output.
    #[arg(long, global = true)]
    quiet: bool,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Validate a survey catalogue and read its inputs; writes nothing.
    ///
    /// Prints, per epoch, the map's points and bounds, the trajectory's keyframes,
    /// length and duration, the barometer's span and rate and the DOM's size,
    /// resolution and CRS; or every problem found, and exits with status 1.
    Check {
        /// The survey catalogue (TOML).
        catalogue: PathBuf,
    },
}

fn run(cli: Cli) -> Result<ExitCode> {
    let show = !cli.quiet && std::io::stderr().is_terminal();
    let started = Instant::now();
    let progress = move |msg: &str| {
        if show {
            eprintln!("[{:6.1} s] {msg}", started.elapsed().as_secs_f64());
        }
    };
    match cli.command {
        Command::Check { catalogue } => {
            let cat = Catalogue::load(&catalogue)?;
            let report = check::check_inputs(&cat);
            if report.ok() {
                println!("{report}");
                Ok(ExitCode::SUCCESS)
            } else {
                eprintln!("{report}");
                Ok(ExitCode::from(1))
            }
        }
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(1)
        }
    }
}
