//! Result tables, printed as aligned text on the terminal and as GitHub markdown in reports.

/// Column alignment.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Align {
    /// Text.
    Left,
    /// Numbers.
    Right,
}

/// A table: a header row and rows of cells (every row as long as the header).
#[derive(Clone, Debug, PartialEq, Eq, Default)]
pub struct Table {
    /// Column titles.
    pub header: Vec<String>,
    /// Alignment per column (missing ones are left-aligned).
    pub align: Vec<Align>,
    /// Rows.
    pub rows: Vec<Vec<String>>,
}

impl Table {
    /// A table with these columns; the first is left-aligned, the others right-aligned.
    pub fn new<S: Into<String>>(header: impl IntoIterator<Item = S>) -> Self {
        let header: Vec<String> = header.into_iter().map(Into::into).collect();
        let align = (0..header.len())
            .map(|i| if i == 0 { Align::Left } else { Align::Right })
            .collect();
        Table {
            header,
            align,
            rows: Vec::new(),
        }
    }

    /// Appends a row, padded or cut to the header's width.
    pub fn push<S: Into<String>>(&mut self, row: impl IntoIterator<Item = S>) {
        let mut r: Vec<String> = row.into_iter().map(Into::into).collect();
        r.resize(self.header.len(), String::new());
        self.rows.push(r);
    }

    fn align(&self, i: usize) -> Align {
        self.align.get(i).copied().unwrap_or(Align::Left)
    }

    fn widths(&self) -> Vec<usize> {
        (0..self.header.len())
            .map(|i| {
                std::iter::once(&self.header[i])
                    .chain(self.rows.iter().map(|r| &r[i]))
                    .map(|c| c.chars().count())
                    .max()
                    .unwrap_or(0)
            })
            .collect()
    }

    fn pad(&self, cell: &str, i: usize, w: usize) -> String {
        let n = cell.chars().count();
        let fill = " ".repeat(w.saturating_sub(n));
        match self.align(i) {
            Align::Left => format!("{cell}{fill}"),
            Align::Right => format!("{fill}{cell}"),
        }
    }

    /// Aligned plain text: header, a rule, rows; columns separated by two spaces.
    pub fn to_text(&self) -> String {
        let w = self.widths();
        let line = |cells: &[String]| {
            let parts: Vec<String> = cells
                .iter()
                .enumerate()
                .map(|(i, c)| self.pad(c, i, w[i]))
                .collect();
            parts.join("  ").trim_end().to_owned()
        };
        let mut out = line(&self.header);
        out.push('\n');
        let rule: Vec<String> = w.iter().map(|&n| "-".repeat(n)).collect();
        out.push_str(&rule.join("  "));
        out.push('\n');
        for r in &self.rows {
            out.push_str(&line(r));
            out.push('\n');
        }
        out
    }

    /// GitHub markdown: `| a | b |`, a separator row with `---:` for right-aligned columns,
    /// then the rows; `|` in cells is escaped.
    pub fn to_markdown(&self) -> String {
        let esc = |c: &str| c.replace('|', "\\|");
        let w = self.widths();
        let row = |cells: &[String]| {
            let parts: Vec<String> = cells
                .iter()
                .enumerate()
                .map(|(i, c)| self.pad(&esc(c), i, w[i].max(3)))
                .collect();
            format!("| {} |", parts.join(" | "))
        };
        let mut out = row(&self.header);
        out.push('\n');
        let sep: Vec<String> = (0..self.header.len())
            .map(|i| {
                let n = w[i].max(3);
                match self.align(i) {
                    Align::Left => "-".repeat(n),
                    Align::Right => format!("{}:", "-".repeat(n - 1)),
                }
            })
            .collect();
        out.push_str(&format!("| {} |", sep.join(" | ")));
        out.push('\n');
        for r in &self.rows {
            out.push_str(&row(r));
            out.push('\n');
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn markdown_and_text_layouts() {
        let mut t = Table::new(["strategy", "success"]);
        t.push(["tf", "91 %"]);
        t.push(["a|b", "7"]);
        assert_eq!(
            t.to_markdown(),
            "| strategy | success |\n| -------- | ------: |\n| tf       |    91 % |\n| a\\|b     |       7 |\n"
        );
        assert_eq!(
            t.to_text(),
            "strategy  success\n--------  -------\ntf           91 %\na|b             7\n"
        );
    }
}
