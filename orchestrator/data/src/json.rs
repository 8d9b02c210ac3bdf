//! The JSON colro writes (`summary.json`, every `--json`): serde_json's
//! pretty printer with one change, no negative zero. A mean of values that
//! cancel, or `-x * 0.0`, is `-0.0` in f64, and `-0.0` in a file reads as a
//! sign where there is none.
//!
//! Done in the formatter rather than by a pass over `serde_json::Value`:
//! `Value`'s maps are sorted, which would reorder every file's keys.

use std::io;

use serde::Serialize;
use serde_json::ser::{Formatter, PrettyFormatter};

/// `serde_json::to_string_pretty`, with every `-0.0` written as `0.0`.
pub fn to_string_pretty<T: Serialize + ?Sized>(value: &T) -> serde_json::Result<String> {
    let mut out = Vec::new();
    let mut ser = serde_json::Serializer::with_formatter(
        &mut out,
        NoNegativeZero(PrettyFormatter::with_indent(b"  ")),
    );
    value.serialize(&mut ser)?;
    // serde_json writes only valid UTF-8.
    Ok(String::from_utf8(out).expect("serde_json writes UTF-8"))
}

/// Print `value` on stdout as one JSON object with the output directory
/// first as `out` (`sweep --json`, `monte-carlo --json`): the object the
/// study wrote to its directory, and where.
fn print_with_out<T: Serialize>(value: &T, out: &std::path::Path) -> anyhow::Result<()> {
    #[derive(Serialize)]
    struct WithOut<'a, T> {
        out: String,
        #[serde(flatten)]
        value: &'a T,
    }
    println!(
        "{}",
        to_string_pretty(&WithOut {
            out: out.display().to_string(),
            value,
        })?
    );
    Ok(())
}

/// How a study (`sweep`, `monte-carlo`) reports: with `json`, `value` (the
/// summary it wrote, with `out`) alone on stdout and the table and `wrote`
/// line on stderr; otherwise those on stdout. `quiet` drops the table and
/// `wrote` line either way.
pub fn report_study<T: Serialize>(
    json: bool,
    quiet: bool,
    table: &str,
    wrote: &str,
    value: &T,
    out: &std::path::Path,
) -> anyhow::Result<()> {
    if json {
        if !quiet {
            eprint!("{table}");
            eprintln!("{wrote}");
        }
        print_with_out(value, out)
    } else {
        if !quiet {
            print!("{table}");
            println!("{wrote}");
        }
        Ok(())
    }
}

/// A formatter that writes `-0.0` as `0.0` and leaves the rest to `F`.
/// Delegates every method `PrettyFormatter` overrides (the layout); the
/// others are the trait's defaults in both.
struct NoNegativeZero<F>(F);

impl<F: Formatter> Formatter for NoNegativeZero<F> {
    fn write_f64<W: ?Sized + io::Write>(&mut self, w: &mut W, v: f64) -> io::Result<()> {
        // -0.0 == 0.0: only the zeros take this branch, NaN never does.
        self.0.write_f64(w, if v == 0.0 { 0.0 } else { v })
    }
    fn write_f32<W: ?Sized + io::Write>(&mut self, w: &mut W, v: f32) -> io::Result<()> {
        self.0.write_f32(w, if v == 0.0 { 0.0 } else { v })
    }
    fn begin_array<W: ?Sized + io::Write>(&mut self, w: &mut W) -> io::Result<()> {
        self.0.begin_array(w)
    }
    fn end_array<W: ?Sized + io::Write>(&mut self, w: &mut W) -> io::Result<()> {
        self.0.end_array(w)
    }
    fn begin_array_value<W: ?Sized + io::Write>(
        &mut self,
        w: &mut W,
        first: bool,
    ) -> io::Result<()> {
        self.0.begin_array_value(w, first)
    }
    fn end_array_value<W: ?Sized + io::Write>(&mut self, w: &mut W) -> io::Result<()> {
        self.0.end_array_value(w)
    }
    fn begin_object<W: ?Sized + io::Write>(&mut self, w: &mut W) -> io::Result<()> {
        self.0.begin_object(w)
    }
    fn end_object<W: ?Sized + io::Write>(&mut self, w: &mut W) -> io::Result<()> {
        self.0.end_object(w)
    }
    fn begin_object_key<W: ?Sized + io::Write>(
        &mut self,
        w: &mut W,
        first: bool,
    ) -> io::Result<()> {
        self.0.begin_object_key(w, first)
    }
    fn end_object_key<W: ?Sized + io::Write>(&mut self, w: &mut W) -> io::Result<()> {
        self.0.end_object_key(w)
    }
    fn begin_object_value<W: ?Sized + io::Write>(&mut self, w: &mut W) -> io::Result<()> {
        self.0.begin_object_value(w)
    }
    fn end_object_value<W: ?Sized + io::Write>(&mut self, w: &mut W) -> io::Result<()> {
        self.0.end_object_value(w)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Serialize)]
    struct Doc {
        name: &'static str,
        zero: f64,
        small: f32,
        list: Vec<f64>,
        nested: Option<Vec<Option<f64>>>,
        empty: Vec<u8>,
        map: std::collections::BTreeMap<&'static str, f64>,
    }

    fn doc(z: f64) -> Doc {
        Doc {
            name: "a \"quoted\" name",
            zero: z,
            small: z as f32,
            list: vec![1.5, z, -2.25, f64::MIN_POSITIVE],
            nested: Some(vec![Some(z), None]),
            empty: Vec::new(),
            map: [("x", z), ("y", -1e-300)].into_iter().collect(),
        }
    }

    #[test]
    fn negative_zero_is_written_as_zero() {
        let s = to_string_pretty(&doc(-0.0)).unwrap();
        assert!(!s.contains("-0.0") && !s.contains("-0,"), "{s}");
        // Every other number, and the layout, as serde_json writes them.
        assert_eq!(s, serde_json::to_string_pretty(&doc(0.0)).unwrap());
        // Negative numbers that are not zero keep their sign.
        assert!(s.contains("-2.25") && s.contains("-1e-300"), "{s}");
    }
}
