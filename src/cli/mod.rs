//! Argument parsing and command dispatch.

mod args;
#[cfg(feature = "batch")]
mod batch;
mod bench;
mod boxes;
mod calibrate;
mod commands;
#[cfg(feature = "batch")]
mod dataset;
#[cfg(feature = "batch")]
mod db;
mod demo;
mod eval;
mod eval_modes;
mod fuse;
mod hotspots;
mod radiometry;
mod register;
mod synth;

use clap::Parser;

/// The flag of a library option named in an error message.
fn flag(option: &str) -> String {
    format!("--{}", option.replace('_', "-"))
}

pub fn run() -> i32 {
    let cli = args::Cli::parse();
    match commands::dispatch(cli) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("irfuse: error: {}", e.message_with_options(flag));
            e.exit_code()
        }
    }
}
