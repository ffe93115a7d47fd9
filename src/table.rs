//! The one table writer of every report and summary: `report.md` (the chip's
//! and memory mode's), the provenance, `docs/config.md`, experiments' and
//! sensitivity's `results.md`, and the aligned tables `pmsim compare` prints.
//! The reports hold numbers; they choose each cell's text, and this writes
//! the cells out.

/// One cell of a table.
#[derive(Clone, Debug, PartialEq)]
pub enum Cell {
    /// Written as it is, with a space on each side in Markdown (`| x |`; an
    /// empty text gives `|  |`), and a `|` inside it escaped.
    Text(String),
    /// Nothing at all: `| |` in Markdown, as a table without a header writes
    /// its header row, or a row leaves out the numbers a failed run lacks.
    Blank,
}

impl From<String> for Cell {
    fn from(text: String) -> Cell {
        Cell::Text(text)
    }
}

impl From<&str> for Cell {
    fn from(text: &str) -> Cell {
        Cell::Text(text.to_string())
    }
}

impl From<&String> for Cell {
    fn from(text: &String) -> Cell {
        Cell::Text(text.clone())
    }
}

/// How a column of an aligned text table lines up.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Align {
    Left,
    Right,
}

/// A header and rows of cells.
#[derive(Clone, Debug, Default)]
pub struct Table {
    header: Vec<Cell>,
    rows: Vec<Vec<Cell>>,
}

impl Table {
    pub fn new<C: Into<Cell>>(header: impl IntoIterator<Item = C>) -> Table {
        Table {
            header: header.into_iter().map(Into::into).collect(),
            rows: Vec::new(),
        }
    }

    /// A table of `columns` columns whose header row is blank (Markdown
    /// needs one): a list of names and values.
    pub fn headless(columns: usize) -> Table {
        Table::new(vec![Cell::Blank; columns])
    }

    pub fn row<C: Into<Cell>>(&mut self, cells: impl IntoIterator<Item = C>) -> &mut Table {
        self.rows.push(cells.into_iter().map(Into::into).collect());
        self
    }

    pub fn rows(&self) -> usize {
        self.rows.len()
    }

    /// The table in Markdown, every line ended with a newline.
    pub fn markdown(&self) -> String {
        let mut s = String::new();
        markdown_line(&mut s, &self.header);
        s.push('|');
        s.push_str(&"---|".repeat(self.header.len()));
        s.push('\n');
        for row in &self.rows {
            markdown_line(&mut s, row);
        }
        s
    }

    /// The table for a terminal: the header then the rows, each line
    /// indented by two spaces, the columns two spaces apart and padded to
    /// their widest cell as `align` says (a column beyond `align` to the left).
    pub fn aligned(&self, align: &[Align]) -> String {
        let text = |c: &Cell| match c {
            Cell::Text(t) => t.clone(),
            Cell::Blank => String::new(),
        };
        let lines: Vec<Vec<String>> = std::iter::once(&self.header)
            .chain(&self.rows)
            .map(|r| r.iter().map(text).collect())
            .collect();
        let columns = lines.iter().map(Vec::len).max().unwrap_or(0);
        let widths: Vec<usize> = (0..columns)
            .map(|i| {
                lines
                    .iter()
                    .filter_map(|l| l.get(i))
                    .map(|c| c.chars().count())
                    .max()
                    .unwrap_or(0)
            })
            .collect();
        let mut s = String::new();
        for line in &lines {
            for (i, cell) in line.iter().enumerate() {
                let pad = " ".repeat(widths[i] - cell.chars().count());
                s.push_str("  ");
                match align.get(i).copied().unwrap_or(Align::Left) {
                    Align::Left => {
                        s.push_str(cell);
                        s.push_str(&pad);
                    }
                    Align::Right => {
                        s.push_str(&pad);
                        s.push_str(cell);
                    }
                }
            }
            s.push('\n');
        }
        s
    }
}

fn markdown_line(s: &mut String, cells: &[Cell]) {
    s.push('|');
    for cell in cells {
        match cell {
            Cell::Text(t) => {
                s.push(' ');
                s.push_str(&t.replace('|', "\\|"));
                s.push_str(" |");
            }
            Cell::Blank => s.push_str(" |"),
        }
    }
    s.push('\n');
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn markdown_has_a_header_a_rule_and_a_line_a_row() {
        let mut t = Table::new(["kind", "bytes"]);
        t.row(["kd_node", "16"]).row(["", "0"]);
        assert_eq!(
            t.markdown(),
            "| kind | bytes |\n|---|---|\n| kd_node | 16 |\n|  | 0 |\n"
        );
    }

    #[test]
    fn a_blank_cell_is_one_space_and_a_pipe_in_a_cell_is_escaped() {
        let mut t = Table::headless(2);
        t.row([Cell::from("command"), Cell::Blank]);
        t.row(["a|b", "`x|y`"]);
        assert_eq!(
            t.markdown(),
            "| | |\n|---|---|\n| command | |\n| a\\|b | `x\\|y` |\n"
        );
    }

    #[test]
    fn aligned_pads_each_column_to_its_widest_cell() {
        let mut t = Table::new(["field", "A"]);
        t.row(["cycles", "1200"]).row(["x", "7"]);
        assert_eq!(
            t.aligned(&[Align::Left, Align::Right]),
            "  field      A\n  cycles  1200\n  x          7\n"
        );
    }
}
