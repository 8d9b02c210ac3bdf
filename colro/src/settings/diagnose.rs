//! A launch file's errors where they are: the line and column of a
//! syntax error, an unknown key (with its table and a "did you mean"), a
//! value of the wrong type or out of range that the file sets; and which
//! `--set` broke a file that parses alone.

use super::apply_override;
use crate::config::error::{ConfigError, Place};
use crate::config::{Launch, MOVED_KEYS};

/// The text's own error as the parser gives it, at its place (or, without
/// a span, as a message alone).
pub(super) fn syntax(file: &str, text: &str, e: &toml::de::Error) -> ConfigError {
    match e.span() {
        Some(span) => {
            let Place { line, column } = Place::of(text, span.start);
            // serde names an unknown key but not its table, and a value of
            // the wrong type not at all: the key whose text holds the place
            // says both.
            let message = match key_at(text, span.start) {
                Some(key) if e.message().starts_with("unknown field") => {
                    described(e.message(), Some(parent(&key)))
                }
                Some(key) => format!("key `{key}`: {}", one_line(e.message())),
                None => one_line(e.message()),
            };
            ConfigError::Syntax {
                file: file.into(),
                line,
                column,
                message,
            }
        }
        None => ConfigError::Parse {
            file: file.into(),
            message: one_line(e.message()),
        },
    }
}

/// The dotted path of the innermost key whose key or value text holds
/// byte `offset` of the launch file (`uavs[1].position`).
fn key_at(text: &str, offset: usize) -> Option<String> {
    use toml::de::{DeTable, DeValue};
    fn walk(table: &DeTable, offset: usize, path: String) -> Option<String> {
        for (k, v) in table.iter() {
            let name = if path.is_empty() {
                k.get_ref().to_string()
            } else {
                format!("{path}.{}", k.get_ref())
            };
            if k.span().contains(&offset) {
                return Some(name);
            }
            match v.get_ref() {
                DeValue::Table(t) => {
                    if let Some(found) = walk(t, offset, name.clone()) {
                        return Some(found);
                    }
                }
                DeValue::Array(a) => {
                    for (i, x) in a.iter().enumerate() {
                        let item = format!("{name}[{i}]");
                        if let DeValue::Table(t) = x.get_ref()
                            && let Some(found) = walk(t, offset, item.clone())
                        {
                            return Some(found);
                        }
                        if x.span().contains(&offset) {
                            return Some(item);
                        }
                    }
                }
                _ => {}
            }
            if v.span().contains(&offset) {
                return Some(name);
            }
        }
        None
    }
    walk(DeTable::parse(text).ok()?.get_ref(), offset, String::new())
}

/// `a.b` of `a.b.c`; "" of a top-level key.
fn parent(key: &str) -> &str {
    key.rsplit_once('.').map_or("", |(head, _)| head)
}

/// serde's message on one line, with a "did you mean" for a mistyped key
/// ([`described`]); a message read from a table value ends with the table
/// it is in ("…\nin `planner`").
fn one_line(message: &str) -> String {
    let message = message.trim();
    match message.rsplit_once("\nin `") {
        Some((head, rest)) => described(head, rest.strip_suffix('`')),
        None => described(message, None),
    }
}

/// `message` on one line, in `table`: "unknown field `horizn`, expected
/// one of `solver`, …" becomes "unknown key `planner.horizn`; did you mean
/// `planner.horizon`? (the keys here: `solver`, …)".
fn described(message: &str, table: Option<&str>) -> String {
    let head = message.split_whitespace().collect::<Vec<_>>().join(" ");
    let table = table.filter(|t| !t.is_empty());
    let Some(rest) = head.strip_prefix("unknown field `") else {
        return cut(&match table {
            Some(t) => format!("{head} (in `{t}`)"),
            None => head,
        });
    };
    let Some((name, expected)) = rest.split_once('`') else {
        return cut(&head);
    };
    let keys = expected
        .trim_start_matches(", expected one of ")
        .trim_start_matches(", expected ");
    let full = match table {
        Some(t) => format!("{t}.{name}"),
        None => name.to_string(),
    };
    let mut out = format!("unknown key `{full}`");
    if let Some(near) = did_you_mean(&full, &head) {
        out.push_str(&format!("; did you mean `{near}`?"));
    }
    if keys.contains('`') {
        out.push_str(&format!(" (the keys here: {keys})"));
    }
    cut(&out)
}

/// A range error of a key the file sets, with the place of its value
/// there; one of a default or a `--set` stays as it is.
pub(super) fn placed(e: ConfigError, text: &str, overrides: &[String]) -> ConfigError {
    match e {
        ConfigError::Invalid {
            file,
            key,
            reason,
            at: None,
        } => {
            let overridden = overrides.iter().any(|arg| {
                let set = arg.split_once('=').map_or(arg.as_str(), |(k, _)| k).trim();
                key == set
                    || key.starts_with(&format!("{set}."))
                    || set.starts_with(&format!("{key}."))
            });
            let at = if overridden { None } else { locate(text, &key) };
            ConfigError::Invalid {
                file,
                key,
                reason,
                at,
            }
        }
        e => e,
    }
}

/// Where the file sets `key`, a dotted path whose parts may carry an index
/// (`uavs[2].position`): the start of its value.
fn locate(text: &str, key: &str) -> Option<Place> {
    written(text, key).map(|(_, value)| value)
}

/// Where the file writes `key` (as [`locate`]'s): the start of the key's
/// last part and of its value.
fn written(text: &str, key: &str) -> Option<(Place, Place)> {
    use toml::de::{DeTable, DeValue};
    let root = DeTable::parse(text).ok()?;
    let mut table: &DeTable = root.get_ref();
    let mut found = None;
    for part in key.split('.') {
        if let Some((_, v)) = found {
            let DeValue::Table(t) = toml::Spanned::get_ref(v) else {
                return None;
            };
            table = t;
        }
        let (name, index) = match part.split_once('[') {
            Some((name, rest)) => (name, Some(rest.strip_suffix(']')?.parse::<usize>().ok()?)),
            None => (part, None),
        };
        let (k, v) = table.get_key_value(name)?;
        found = Some((
            k,
            match (index, v.get_ref()) {
                (None, _) => v,
                (Some(i), DeValue::Array(a)) => a.get(i)?,
                _ => return None,
            },
        ));
    }
    found.map(|(k, v)| {
        (
            Place::of(text, k.span().start),
            Place::of(text, v.span().start),
        )
    })
}

/// A key that moved ([`MOVED_KEYS`]) and is still written in the file or a
/// `--set`: the file's first, at the place it writes it, else the first
/// `--set` that names one.
pub(super) fn moved(
    file: &str,
    text: &str,
    base: &toml::Table,
    overrides: &[String],
) -> Result<(), ConfigError> {
    let first = MOVED_KEYS
        .iter()
        .filter(|(old, _)| sets(base, old))
        .map(|&(old, new)| (written(text, old).map(|(at, _)| at), old, new))
        .min_by_key(|(at, ..)| at.map_or((usize::MAX, 0), |p| (p.line, p.column)));
    if let Some((at, old, new)) = first {
        let message = moved_to(old, new);
        return Err(match at {
            Some(at) => ConfigError::Syntax {
                file: file.into(),
                line: at.line,
                column: at.column,
                message,
            },
            None => ConfigError::Parse {
                file: file.into(),
                message,
            },
        });
    }
    for arg in overrides {
        let mut alone = toml::Table::new();
        if apply_override(&mut alone, arg).is_err() {
            continue;
        }
        if let Some((old, new)) = MOVED_KEYS.iter().find(|(old, _)| sets(&alone, old)) {
            return Err(ConfigError::Override {
                arg: arg.clone(),
                reason: moved_to(old, new),
            });
        }
    }
    Ok(())
}

/// Whether `table` sets the dotted `key`.
fn sets(table: &toml::Table, key: &str) -> bool {
    let mut parts = key.split('.');
    let mut v = parts.next().and_then(|p| table.get(p));
    for part in parts {
        v = v.and_then(|v| v.get(part));
    }
    v.is_some()
}

/// "`planner.pso-particles` is now `planner.pso.particles` ([planner.pso]
/// particles)": the new key dotted and as its table writes it.
fn moved_to(old: &str, new: &str) -> String {
    let (table, key) = new.rsplit_once('.').expect("a moved key is in a table");
    format!("`{old}` is now `{new}` ([{table}] {key})")
}

/// A parse error is the file's unless the file alone parses: then it is
/// the first `--set` that breaks it, with a "did you mean" for a mistyped
/// key.
pub(super) fn blame(
    file: &str,
    text: &str,
    base: &toml::Table,
    overrides: &[String],
    e: &toml::de::Error,
) -> ConfigError {
    let fits = |t: toml::Table| t.try_into::<Launch>().map_err(|e| e.to_string());
    if !overrides.is_empty() && fits(base.clone()).is_ok() {
        for arg in overrides {
            let mut one = base.clone();
            if apply_override(&mut one, arg).is_err() {
                continue;
            }
            if let Err(message) = fits(one) {
                return ConfigError::Override {
                    arg: arg.clone(),
                    reason: one_line(&message),
                };
            }
        }
    }
    // The file's own error: read from its text, the parser knows where.
    match toml::from_str::<Launch>(text) {
        Err(spanned) => syntax(file, text, &spanned),
        Ok(_) => ConfigError::Parse {
            file: file.into(),
            message: one_line(&e.to_string()),
        },
    }
}

/// The known key nearest to `key`'s last part, from serde's "unknown field
/// `x`, expected one of `a`, `b`" message, within an edit distance of 2.
fn did_you_mean(key: &str, message: &str) -> Option<String> {
    let (head, last) = key.rsplit_once('.').map_or(("", key), |(h, l)| (h, l));
    let expected = message.split("expected").nth(1)?;
    let names = expected.split('`').skip(1).step_by(2);
    let (best, d) = names
        .map(|n| (n, strsim::levenshtein(last, n)))
        .min_by_key(|&(_, d)| d)?;
    (d <= 2 && d > 0).then(|| {
        if head.is_empty() {
            best.to_string()
        } else {
            format!("{head}.{best}")
        }
    })
}

/// A parser's message cut to a screenful: a deeply nested file makes the
/// toml crate print its whole context (~400 KB on one line).
fn cut(message: &str) -> String {
    const MAX: usize = 2000;
    if message.len() <= MAX {
        return message.to_string();
    }
    let mut end = MAX;
    while !message.is_char_boundary(end) {
        end -= 1;
    }
    format!("{}… ({} more bytes)", &message[..end], message.len() - end)
}
