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

use clap::{ArgMatches, CommandFactory, FromArgMatches};

/// Library options whose flag is not their name with `-` for `_`: (command, library name,
/// flag); a command of "" stands for every command, and the first row that applies wins.
const RENAMED: &[(&str, &str, &str)] = &[
    // `temps` takes the object distance of the temperatures as `--distance`; `fuse` and
    // `batch`, whose `--distance` is the scene distance of the calibration prior, as
    // `--object-distance`.
    ("temps", "distance_m", "--distance"),
    ("", "distance_m", "--object-distance"),
    ("", "reflected_temp_c", "--reflected-temp"),
    ("", "max_jump_px", "--max-jump"),
];

/// How `command` spells the library option `option` named in an error message
/// (`irfuse::Error::message_with_options`): by [`RENAMED`], else `--name-with-dashes` where the
/// command has that flag. A name it has no flag for (a path in a run database's recorded
/// options such as `fuse.thermal`, an option of another command) is kept as `` `name` ``.
fn spell(command: &clap::Command, option: &str) -> String {
    let name = command.get_name();
    if let Some((_, _, flag)) = RENAMED
        .iter()
        .find(|(c, o, _)| *o == option && (c.is_empty() || *c == name))
    {
        return flag.to_string();
    }
    let long = option.replace('_', "-");
    if command
        .get_arguments()
        .any(|a| a.get_long() == Some(long.as_str()))
    {
        format!("--{long}")
    } else {
        format!("`{option}`")
    }
}

/// The (sub)command that `matches` ran, e.g. `merge` for `irfuse db merge`.
fn ran(mut command: clap::Command, mut matches: &ArgMatches) -> clap::Command {
    while let Some((name, sub)) = matches.subcommand() {
        let Some(c) = command.find_subcommand(name).cloned() else {
            break;
        };
        command = c;
        matches = sub;
    }
    command
}

pub fn run() -> i32 {
    let matches = args::Cli::command().get_matches();
    let cli = args::Cli::from_arg_matches(&matches)
        .unwrap_or_else(|e| e.format(&mut args::Cli::command()).exit());
    match commands::dispatch(cli) {
        Ok(code) => code,
        Err(e) => {
            let command = ran(args::Cli::command(), &matches);
            eprintln!(
                "irfuse: error: {}",
                e.message_with_options(|o| spell(&command, o))
            );
            e.exit_code()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn command(path: &[&str]) -> clap::Command {
        let mut c = args::Cli::command();
        for name in path {
            c = c.find_subcommand(name).unwrap().clone();
        }
        c
    }

    #[test]
    fn library_options_are_spelt_as_the_command_s_flags() {
        let fuse = command(&["fuse"]);
        let temps = command(&["temps"]);
        let spelt = |c: &clap::Command, e: &irfuse::Error| e.message_with_options(|o| spell(c, o));
        // A message of the library, as `fuse` and `temps` print it.
        let dir = tempfile::tempdir().unwrap();
        let e = irfuse::io::dji_sdk::load(dir.path()).unwrap_err();
        assert!(e.to_string().contains("`dji_sdk` "), "{e}");
        let m = spelt(&temps, &e);
        assert!(m.starts_with("invalid input: --dji-sdk "), "{m}");
        assert_eq!(spelt(&fuse, &e), m);
        let e = irfuse::io::dji_sdk::no_sdk_error(std::path::Path::new("f.jpg"));
        let m = spelt(&temps, &e);
        assert!(
            m.contains(" --dji-sdk DIR or ") && m.contains("; --raw writes"),
            "{m}"
        );
        // `fuse` has no `--raw`: the library's name is kept.
        assert!(spelt(&fuse, &e).contains("; `raw` writes"));
        // A library name that is not the flag, per command.
        let e = irfuse::Error::bad_option("distance_m", "`distance_m` NaN is not a number");
        assert_eq!(
            spelt(&temps, &e),
            "invalid input: --distance NaN is not a number"
        );
        assert_eq!(
            spelt(&fuse, &e),
            "invalid input: --object-distance NaN is not a number"
        );
        let e = irfuse::Error::bad_option("reflected_temp_c", "`reflected_temp_c` x");
        assert_eq!(spelt(&fuse, &e), "invalid input: --reflected-temp x");
        let e = irfuse::Error::bad_option("alpha", "`alpha` applies to `mode` weighted only");
        assert_eq!(
            spelt(&fuse, &e),
            "invalid input: --alpha applies to --mode weighted only"
        );
    }

    #[cfg(feature = "batch")]
    #[test]
    fn a_run_database_refusal_names_flags_and_keeps_option_paths() {
        let batch = command(&["batch"]);
        // `thumb_width` is a path of the database's recorded options (its literal text), not
        // the option, although `batch` has a `--thumb-width`.
        let e = irfuse::Error::bad_option_with_literals(
            "db",
            "r.sqlite: `fuse.thermal`, `thumb_width` differ; use another `db`, or `force` to \
             start it over",
            vec!["fuse.thermal".into(), "thumb_width".into()],
        );
        assert_eq!(
            e.message_with_options(|o| spell(&batch, o)),
            "invalid input: r.sqlite: `fuse.thermal`, `thumb_width` differ; use another --db, \
             or --force to start it over"
        );
        let dataset = command(&["dataset"]);
        let e = irfuse::Error::bad_option("out", "x: use another `out` or `force`");
        assert_eq!(
            e.message_with_options(|o| spell(&dataset, o)),
            "invalid input: x: use another --out or --force"
        );
    }
}
