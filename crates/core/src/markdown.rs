//! The one Markdown table formatter of the toolkit: every report, summary and printed
//! table (`eval`'s `summary.md`, the experiment report, the demo, the case studies, the
//! diagnostics, `dataset stats`) renders through [`Table`], so they all look alike.

/// A Markdown table: a header row and body rows of the same width.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Table {
    header: Vec<String>,
    rows: Vec<Vec<String>>,
}

impl Table {
    /// A table with these column headers.
    pub fn new<S: Into<String>>(header: impl IntoIterator<Item = S>) -> Self {
        Self {
            header: header.into_iter().map(Into::into).collect(),
            rows: Vec::new(),
        }
    }

    /// Appends a row.
    ///
    /// # Panics
    /// If the row's width differs from the header's (a programming error of the caller).
    pub fn row<S: Into<String>>(&mut self, cells: impl IntoIterator<Item = S>) -> &mut Self {
        let row: Vec<String> = cells.into_iter().map(Into::into).collect();
        assert_eq!(
            row.len(),
            self.header.len(),
            "a table row of {} cells under {} headers",
            row.len(),
            self.header.len()
        );
        self.rows.push(row);
        self
    }

    /// Number of body rows.
    pub fn len(&self) -> usize {
        self.rows.len()
    }

    /// Whether the table has no body rows.
    pub fn is_empty(&self) -> bool {
        self.rows.is_empty()
    }

    /// The table as Markdown lines, each ending in a newline: `| a | b |`, `|---|---|`,
    /// then the rows; an empty cell is `| |`.
    pub fn render(&self) -> String {
        let line = |cells: &[String]| -> String {
            let mut s = String::from("|");
            for c in cells {
                if c.is_empty() {
                    s.push_str(" |");
                } else {
                    s.push(' ');
                    s.push_str(c);
                    s.push_str(" |");
                }
            }
            s.push('\n');
            s
        };
        let mut out = line(&self.header);
        out.push('|');
        out.push_str(&"---|".repeat(self.header.len()));
        out.push('\n');
        for r in &self.rows {
            out.push_str(&line(r));
        }
        out
    }
}

impl std::fmt::Display for Table {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.render())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn renders_header_rule_and_rows_with_empty_cells_as_one_space() {
        let mut t = Table::new(["method", "HV ↑", "note"]);
        t.row(["BC(P)", "1.5e6", ""])
            .row(["DiffMORL", "1.6e6", "best"]);
        assert_eq!(
            t.render(),
            "| method | HV ↑ | note |\n|---|---|---|\n| BC(P) | 1.5e6 | |\n| DiffMORL | 1.6e6 | best |\n"
        );
        assert_eq!(t.len(), 2);
        assert_eq!(t.to_string(), t.render());
    }

    #[test]
    #[should_panic(expected = "a table row of 1 cells under 2 headers")]
    fn a_row_of_the_wrong_width_is_a_bug() {
        Table::new(["a", "b"]).row(["x"]);
    }
}
