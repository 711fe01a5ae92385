//! Argument parsing and command dispatch.

mod args;
#[cfg(feature = "batch")]
mod batch;
mod bench;
mod boxes;
mod calibrate;
mod commands;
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

pub fn run() -> i32 {
    let cli = args::Cli::parse();
    match commands::dispatch(cli) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("irfuse: error: {e}");
            e.exit_code()
        }
    }
}
