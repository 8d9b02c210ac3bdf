//! The commands' fixed-width text tables (`colro summary`, `inspect`,
//! `bench step`): each column's heading and width said once, every cell
//! right-aligned in its column, one space between columns. Fixed widths,
//! not widths fitted to the contents, so that a table reads the same
//! whatever its numbers and a row can be printed as it is made. Written
//! here, not taken from a table crate: those fit the widths to the
//! contents, which would change the layout the docs' samples show and
//! scripts that cut columns rely on.

use std::fmt::Display;

/// A table being written: its header line first, then a line per row.
#[derive(Debug)]
pub struct Table {
    widths: Vec<usize>,
    text: String,
}

impl Table {
    /// A table of `columns`, (heading, width) each; the header line is
    /// written at once.
    pub fn new<S: AsRef<str>>(columns: &[(S, usize)]) -> Table {
        let mut t = Table {
            widths: columns.iter().map(|c| c.1).collect(),
            text: String::new(),
        };
        let headings: Vec<&str> = columns.iter().map(|c| c.0.as_ref()).collect();
        t.row_of(&headings);
        t
    }

    /// One row, a cell per column (formatted by the caller: precision,
    /// units); a cell wider than its column pushes the rest right.
    pub fn row(&mut self, cells: &[&dyn Display]) {
        self.row_of(cells);
    }

    /// [`Table::row`] of cells of one type (e.g. `String`s).
    pub fn row_of<C: Display>(&mut self, cells: &[C]) {
        assert_eq!(cells.len(), self.widths.len(), "a cell per column");
        for (i, (c, w)) in cells.iter().zip(&self.widths).enumerate() {
            if i > 0 {
                self.text.push(' ');
            }
            self.text.push_str(&format!("{c:>w$}"));
        }
        self.text.push('\n');
    }

    /// The table's text, a newline after every line.
    pub fn finish(self) -> String {
        self.text
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cells_are_right_aligned_in_their_columns_one_space_apart() {
        let mut t = Table::new(&[("k", 3), ("err_m", 6)]);
        t.row(&[&7, &format!("{:.2}", 1.5)]);
        t.row_of(&["12345", "-"]);
        // By hand: "  k" + " " + " err_m"; "  7" + " " + "  1.50"; a cell
        // wider than its column ("12345" in 3) is printed whole.
        assert_eq!(t.finish(), "  k  err_m\n  7   1.50\n12345      -\n");
    }
}
