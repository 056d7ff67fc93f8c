//! A plain table of strings and its three renderings: aligned text for the terminal, Markdown
//! for reports, CSV (RFC 4180 quoting) for spreadsheets and scripts.

/// Column alignment in text and Markdown.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Align {
    /// Text.
    Left,
    /// Numbers.
    Right,
}

impl Table {
    /// An empty table with `headers`, the first `left` columns text, the rest numbers.
    pub fn new(headers: &[&str], left: usize) -> Table {
        Table {
            headers: headers.iter().map(|h| h.to_string()).collect(),
            align: (0..headers.len())
                .map(|i| if i < left { Align::Left } else { Align::Right })
                .collect(),
            ..Default::default()
        }
    }
}

/// A table: a header row and data rows of the same width.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Table {
    /// Column names.
    pub headers: Vec<String>,
    /// Alignment per column.
    pub align: Vec<Align>,
    /// Rows for text and Markdown (formatted).
    pub rows: Vec<Vec<String>>,
    /// Rows for CSV (full precision); `rows` when empty.
    pub csv_rows: Vec<Vec<String>>,
    /// CSV column names; `headers` when empty.
    pub csv_headers: Vec<String>,
}

impl Table {
    fn width(&self, i: usize) -> usize {
        self.rows
            .iter()
            .map(|r| r.get(i).map_or(0, |c| c.chars().count()))
            .chain(std::iter::once(self.headers[i].chars().count()))
            .max()
            .unwrap_or(0)
    }

    fn cell(&self, i: usize, text: &str, w: usize) -> String {
        let pad = w.saturating_sub(text.chars().count());
        match self.align.get(i).copied().unwrap_or(Align::Left) {
            Align::Left => format!("{text}{}", " ".repeat(pad)),
            Align::Right => format!("{}{text}", " ".repeat(pad)),
        }
    }

    /// Aligned columns separated by two spaces, with a rule under the header.
    pub fn to_text(&self) -> String {
        let w: Vec<usize> = (0..self.headers.len()).map(|i| self.width(i)).collect();
        let line = |r: &[String]| {
            r.iter()
                .enumerate()
                .map(|(i, c)| self.cell(i, c, w[i]))
                .collect::<Vec<_>>()
                .join("  ")
                .trim_end()
                .to_string()
        };
        let mut out = line(&self.headers);
        out.push('\n');
        out.push_str(
            &w.iter()
                .map(|&n| "-".repeat(n))
                .collect::<Vec<_>>()
                .join("  "),
        );
        out.push('\n');
        for r in &self.rows {
            out.push_str(&line(r));
            out.push('\n');
        }
        out
    }

    /// A GitHub-flavoured Markdown table.
    pub fn to_markdown(&self) -> String {
        let esc = |s: &str| s.replace('|', "\\|");
        let mut out = format!(
            "| {} |\n|{}|\n",
            self.headers
                .iter()
                .map(|h| esc(h))
                .collect::<Vec<_>>()
                .join(" | "),
            (0..self.headers.len())
                .map(|i| match self.align.get(i) {
                    Some(Align::Right) => "---:",
                    _ => "---",
                })
                .collect::<Vec<_>>()
                .join("|")
        );
        for r in &self.rows {
            out.push_str(&format!(
                "| {} |\n",
                r.iter().map(|c| esc(c)).collect::<Vec<_>>().join(" | ")
            ));
        }
        out
    }

    /// CSV with a header line.
    pub fn to_csv(&self) -> String {
        let quote = |s: &str| {
            if s.contains([',', '"', '\n', '\r']) {
                format!("\"{}\"", s.replace('"', "\"\""))
            } else {
                s.to_string()
            }
        };
        let line = |r: &[String]| r.iter().map(|c| quote(c)).collect::<Vec<_>>().join(",");
        let headers = if self.csv_headers.is_empty() {
            &self.headers
        } else {
            &self.csv_headers
        };
        let rows = if self.csv_rows.is_empty() {
            &self.rows
        } else {
            &self.csv_rows
        };
        let mut out = line(headers);
        out.push('\n');
        for r in rows {
            out.push_str(&line(r));
            out.push('\n');
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn renders() {
        let t = Table {
            headers: vec!["a".into(), "value".into()],
            align: vec![Align::Left, Align::Right],
            rows: vec![vec!["x,y".into(), "1".into()]],
            ..Default::default()
        };
        assert_eq!(t.to_csv(), "a,value\n\"x,y\",1\n");
        assert!(t.to_markdown().contains("|---|---:|"));
        assert_eq!(t.to_text().lines().nth(2).unwrap(), "x,y      1");
    }
}
