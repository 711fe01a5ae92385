//! One error type for the library; the CLI maps each variant to an exit code.
//!
//! The variants a caller may branch on: a bad file ([`Error::Io`], [`Error::Decode`]), a bad
//! option value or combination ([`Error::BadOption`]), a failed registration
//! ([`Error::RegistrationFailed`]), no GPU ([`Error::GpuUnavailable`]) or a GPU that failed
//! ([`Error::GpuFailed`]). Library messages name options by their library name in backticks
//! (`` `edge_strength` ``), never by a command-line flag: the CLI puts its flags in their place
//! ([`Error::BadOption`]'s documentation).

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// A file exists but does not hold a usable image.
    #[error("{path}: cannot decode image: {reason}")]
    Decode { path: PathBuf, reason: String },
    /// An option has a value (or a combination with another option) the engine cannot use.
    /// `option` is its library name (a field of the options struct, e.g. `edge_strength`); the
    /// message names it and any other option as `` `name` ``, which a front end replaces with
    /// its own spelling of the option (the CLI: `--edge-strength`). `literal` lists backticked
    /// text of the message that names no option (e.g. a path in a run database's recorded
    /// options, `` `fuse.thermal` ``): a front end keeps it as it is.
    #[error("invalid input: {message}")]
    BadOption {
        option: &'static str,
        message: String,
        literal: Vec<String>,
    },
    /// The caller asked for something the engine cannot do with these inputs.
    #[error("invalid input: {0}")]
    InvalidInput(String),
    /// A GPU was asked for and there is none this build or this machine can use (the message
    /// keeps the wording of a usage error: exit 2).
    #[error("invalid input: {0}")]
    GpuUnavailable(String),
    /// The GPU failed while working (device lost, validation error, read-back).
    #[error("processing failed: {0}")]
    GpuFailed(String),
    /// The inputs were fine but processing could not produce a trustworthy result.
    #[error("registration failed: {0}")]
    RegistrationFailed(String),
    /// Any other processing failure.
    #[error("processing failed: {0}")]
    Processing(String),
}

impl Error {
    /// Exit code contract (DESIGN §3): 1 processing failure, 2 bad usage or input.
    pub fn exit_code(&self) -> i32 {
        match self {
            Error::Io { .. }
            | Error::Decode { .. }
            | Error::BadOption { .. }
            | Error::InvalidInput(_)
            | Error::GpuUnavailable(_) => 2,
            Error::RegistrationFailed(_) | Error::GpuFailed(_) | Error::Processing(_) => 1,
        }
    }

    /// [`Error::BadOption`] for `option`; `message` names options as `` `name` ``.
    pub fn bad_option(option: &'static str, message: impl Into<String>) -> Self {
        Error::BadOption {
            option,
            message: message.into(),
            literal: Vec::new(),
        }
    }

    /// [`Error::bad_option`] whose message also holds backticked text that names no option:
    /// `literal`, which [`Error::message_with_options`] keeps as it is.
    pub fn bad_option_with_literals(
        option: &'static str,
        message: impl Into<String>,
        literal: Vec<String>,
    ) -> Self {
        Error::BadOption {
            option,
            message: message.into(),
            literal,
        }
    }

    /// The message with every `` `name` `` of an option replaced by `spell(name)` (a front end's
    /// spelling of the option); other text, and an [`Error::BadOption`]'s `literal` text, is kept
    /// as it is.
    pub fn message_with_options(&self, spell: impl Fn(&str) -> String) -> String {
        let text = self.to_string();
        let Error::BadOption { literal, .. } = self else {
            return text;
        };
        let mut out = String::with_capacity(text.len());
        let mut rest = text.as_str();
        while let Some(i) = rest.find('`') {
            let Some(j) = rest[i + 1..].find('`') else {
                break;
            };
            out.push_str(&rest[..i]);
            let name = &rest[i + 1..i + 1 + j];
            if literal.iter().any(|l| l == name) {
                out.push_str(&rest[i..i + 2 + j]);
            } else {
                out.push_str(&spell(name));
            }
            rest = &rest[i + 2 + j..];
        }
        out.push_str(rest);
        out
    }

    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Io {
            path: path.into(),
            source,
        }
    }
}

pub type Result<T, E = Error> = std::result::Result<T, E>;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn options_are_spelt_by_the_front_end_and_exit_codes_kept() {
        let e = Error::bad_option("alpha", "`alpha` applies to `mode` weighted only");
        assert_eq!(
            e.to_string(),
            "invalid input: `alpha` applies to `mode` weighted only"
        );
        let cli = e.message_with_options(|n| format!("--{}", n.replace('_', "-")));
        assert_eq!(
            cli,
            "invalid input: --alpha applies to --mode weighted only"
        );
        assert_eq!(e.exit_code(), 2);
        assert_eq!(Error::GpuUnavailable("none".into()).exit_code(), 2);
        assert_eq!(Error::GpuFailed("lost".into()).exit_code(), 1);
        assert_eq!(Error::RegistrationFailed("x".into()).exit_code(), 1);
        // Literal text of a bad option is kept; other variants are left as they are.
        let e = Error::bad_option_with_literals(
            "db",
            "`fuse.thermal` and `seed` differ; use another `db`",
            vec!["fuse.thermal".into(), "seed".into()],
        );
        assert_eq!(
            e.message_with_options(|n| format!("--{n}")),
            "invalid input: `fuse.thermal` and `seed` differ; use another --db"
        );
        let other = Error::InvalidInput("`a`".into());
        assert_eq!(
            other.message_with_options(|_| "X".into()),
            "invalid input: `a`"
        );
    }
}
