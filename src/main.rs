//! The `irfuse` command line. No algorithm lives here: every command calls the library.

mod cli;

fn main() {
    std::process::exit(cli::run());
}
