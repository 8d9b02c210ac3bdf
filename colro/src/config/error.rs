//! What a launch file that could not be turned into settings gets: the
//! error, and the place in the file it names.

use thiserror::Error;

/// A launch file that could not be turned into settings.
#[derive(Debug, Error)]
pub enum ConfigError {
    #[error("{file}: {message}")]
    Parse { file: String, message: String },
    /// A launch file that is not TOML, or not the launch file's schema: at
    /// its line and column (1-based, in characters).
    #[error("{file}:{line}:{column}: {message}")]
    Syntax {
        file: String,
        line: usize,
        column: usize,
        message: String,
    },
    /// A value out of its range; `at` is where the file sets it (none when
    /// it is a default or a `--set`'s).
    #[error("{file}{}: key `{key}`: {reason}", Place::show(at))]
    Invalid {
        file: String,
        key: String,
        reason: String,
        at: Option<Place>,
    },
    #[error("--set {arg}: {reason}")]
    Override { arg: String, reason: String },
}

/// A line and column of a launch file (1-based; the column in characters).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Place {
    pub line: usize,
    pub column: usize,
}

impl Place {
    /// The place of byte `offset` of `text`.
    pub fn of(text: &str, offset: usize) -> Place {
        let mut offset = offset.min(text.len());
        while !text.is_char_boundary(offset) {
            offset -= 1;
        }
        let before = &text[..offset];
        let start = before.rfind('\n').map_or(0, |i| i + 1);
        Place {
            line: before.matches('\n').count() + 1,
            column: before[start..].chars().count() + 1,
        }
    }

    /// `:line:column`, or nothing.
    pub(crate) fn show(at: &Option<Place>) -> String {
        at.map_or_else(String::new, |p| format!(":{}:{}", p.line, p.column))
    }
}
