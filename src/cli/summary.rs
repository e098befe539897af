//! Plain-text tables for the closing summary: right-aligned columns, one header line.

/// A table of strings with right-aligned columns.
#[derive(Debug, Default)]
pub struct Table {
    header: Vec<String>,
    rows: Vec<Vec<String>>,
}

impl Table {
    /// A table with these column headers.
    pub fn new(header: &[&str]) -> Self {
        Table {
            header: header.iter().map(|s| s.to_string()).collect(),
            rows: Vec::new(),
        }
    }

    /// Appends a row; missing cells are empty, extra cells are dropped.
    pub fn row(&mut self, cells: Vec<String>) {
        let mut cells = cells;
        cells.resize(self.header.len(), String::new());
        self.rows.push(cells);
    }

    /// The table as lines, columns separated by two spaces.
    pub fn render(&self) -> String {
        let width = |s: &str| s.chars().count();
        let widths: Vec<usize> = (0..self.header.len())
            .map(|j| {
                std::iter::once(&self.header)
                    .chain(&self.rows)
                    .map(|r| width(&r[j]))
                    .max()
                    .unwrap_or(0)
            })
            .collect();
        let mut out = String::new();
        for r in std::iter::once(&self.header).chain(&self.rows) {
            let line: Vec<String> = r
                .iter()
                .zip(&widths)
                .map(|(c, &w)| format!("{}{c}", " ".repeat(w - width(c))))
                .collect();
            out.push_str(line.join("  ").trim_end());
            out.push('\n');
        }
        out
    }
}

/// `value (relative error)` against `reference`, or just the value without one.
pub fn with_error(value: f64, reference: Option<f64>) -> String {
    match reference {
        Some(r) if r != 0.0 => format!("{value:.6} ({:.1e})", ((value - r) / r).abs()),
        _ => format!("{value:.6}"),
    }
}

/// Seconds, to a readable precision.
pub fn seconds(t: f64) -> String {
    if t < 10.0 {
        format!("{t:.2} s")
    } else {
        format!("{t:.0} s")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn columns_are_aligned() {
        let mut t = Table::new(&["a", "long header"]);
        t.row(vec!["12345".into(), "x".into()]);
        t.row(vec!["1".into()]);
        let s = t.render();
        let lines: Vec<&str> = s.lines().collect();
        assert_eq!(lines[0], "    a  long header");
        assert_eq!(lines[1], "12345            x");
        assert_eq!(lines[2], "    1");
        assert_eq!(with_error(1.1, Some(1.0)), "1.100000 (1.0e-1)");
        assert_eq!(with_error(1.1, None), "1.100000");
    }
}
