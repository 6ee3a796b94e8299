//! The table writers every report shares: one row of cells becomes a Markdown or a CSV line.

use std::fmt::Write;

/// Column alignment in Markdown.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Align {
    Left,
    Right,
    Center,
}

/// A Markdown table: a header row, the alignment row, then one line per row.
pub fn markdown(columns: &[(&str, Align)], rows: &[Vec<String>]) -> String {
    let mut s = String::new();
    let line = |cells: &mut dyn Iterator<Item = &str>| {
        let cells: Vec<&str> = cells.collect();
        format!("| {} |", cells.join(" | "))
    };
    let _ = writeln!(s, "{}", line(&mut columns.iter().map(|c| c.0)));
    let rule: Vec<&str> = columns
        .iter()
        .map(|c| match c.1 {
            Align::Left => "---",
            Align::Right => "---:",
            Align::Center => ":---:",
        })
        .collect();
    let _ = writeln!(s, "{}", line(&mut rule.into_iter()));
    for r in rows {
        let _ = writeln!(s, "{}", line(&mut r.iter().map(String::as_str)));
    }
    s
}

/// A CSV table (RFC 4180 quoting): the header line, then one line per row.
pub fn csv(columns: &[&str], rows: &[Vec<String>]) -> String {
    let mut s = String::new();
    let line = |cells: &mut dyn Iterator<Item = &str>| {
        let cells: Vec<String> = cells.map(csv_field).collect();
        cells.join(",")
    };
    let _ = writeln!(s, "{}", line(&mut columns.iter().copied()));
    for r in rows {
        let _ = writeln!(s, "{}", line(&mut r.iter().map(String::as_str)));
    }
    s
}

/// A field quoted when it holds a comma, a quote or a line break.
fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn markdown_has_header_rule_and_rows() {
        let md = markdown(
            &[
                ("a", Align::Left),
                ("b", Align::Right),
                ("c", Align::Center),
            ],
            &[vec!["1".into(), "2".into(), "3".into()]],
        );
        assert_eq!(md, "| a | b | c |\n| --- | ---: | :---: |\n| 1 | 2 | 3 |\n");
    }

    #[test]
    fn csv_quotes_fields_with_commas_and_quotes() {
        let out = csv(&["x", "y"], &[vec!["a,b".into(), "say \"hi\"".into()]]);
        assert_eq!(out, "x,y\n\"a,b\",\"say \"\"hi\"\"\"\n");
    }
}
