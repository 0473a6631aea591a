//! Recorded signals from CSV: a header row of signal names, then one row per sample.

use std::fmt;
use std::io::Read;
use std::path::Path;
use tfstl::stl::{Signals, StlError};

/// Signals read from a table, stored `[signal][t]` as the evaluator wants them.
#[derive(Clone, Debug, PartialEq)]
pub struct SignalTable {
    names: Vec<String>,
    n: usize,
    data: Vec<f32>,
}

/// Why a signal table could not be read; displays as one line `SOURCE[:LINE]: message`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct CsvError {
    /// The file (as the user named it).
    pub source: String,
    /// 1-based line, where one applies.
    pub line: Option<u64>,
    /// What is wrong.
    pub message: String,
}

impl fmt::Display for CsvError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.line {
            Some(l) => write!(f, "{}:{l}: {}", self.source, self.message),
            None => write!(f, "{}: {}", self.source, self.message),
        }
    }
}

impl std::error::Error for CsvError {}

impl SignalTable {
    /// Reads the CSV file at `path`.
    pub fn from_path(path: &Path) -> Result<Self, CsvError> {
        let source = path.display().to_string();
        let file = std::fs::File::open(path).map_err(|e| CsvError {
            source: source.clone(),
            line: None,
            message: format!("cannot read: {e}"),
        })?;
        Self::from_reader(&source, file)
    }

    /// Reads CSV from `r`; `source` names it in errors.
    pub fn from_reader(source: &str, mut r: impl Read) -> Result<Self, CsvError> {
        let err = |line: Option<u64>, message: String| CsvError {
            source: source.to_owned(),
            line,
            message,
        };
        let mut buf = Vec::new();
        r.read_to_end(&mut buf)
            .map_err(|e| err(None, format!("cannot read: {e}")))?;
        let lines = Lines::new(&buf);
        let csv_err = |e: csv::Error| {
            let line = e.position().map(|p| lines.at(p.byte()));
            let message = match e.kind() {
                csv::ErrorKind::Utf8 { .. } => "not valid UTF-8".to_owned(),
                _ => e.to_string(),
            };
            err(line, message)
        };
        let mut rdr = csv::ReaderBuilder::new()
            .has_headers(true)
            .flexible(true)
            .trim(csv::Trim::All)
            .from_reader(&buf[..]);
        let header = rdr.headers().map_err(csv_err)?.clone();
        let header_line = header.position().map_or(1, |p| lines.at(p.byte()));
        if header.is_empty() {
            return Err(err(
                None,
                "empty file; expected a header row of signal names".to_owned(),
            ));
        }
        let names: Vec<String> = header.iter().map(str::to_owned).collect();
        for (j, name) in names.iter().enumerate() {
            if name.is_empty() {
                return Err(err(
                    Some(header_line),
                    format!("column {} has no name", j + 1),
                ));
            }
            if names[..j].contains(name) {
                return Err(err(Some(header_line), format!("duplicate column `{name}`")));
            }
        }
        let k = names.len();
        // Row-major while reading, transposed at the end.
        let mut rows: Vec<f32> = Vec::new();
        let mut n = 0usize;
        for rec in rdr.records() {
            let rec = rec.map_err(csv_err)?;
            let line = rec.position().map(|p| lines.at(p.byte()));
            if rec.len() != k {
                return Err(err(
                    line,
                    format!("expected {k} fields, found {}", rec.len()),
                ));
            }
            for (j, field) in rec.iter().enumerate() {
                let v = match field.parse::<f32>() {
                    Ok(v) if v.is_finite() => v,
                    Ok(_) => {
                        return Err(err(
                            line,
                            format!(
                                "column `{}`: expected a finite number, found `{field}`",
                                names[j]
                            ),
                        ));
                    }
                    Err(_) if field.is_empty() => {
                        return Err(err(
                            line,
                            format!(
                                "column `{}`: expected a number, found an empty field",
                                names[j]
                            ),
                        ));
                    }
                    Err(_) => {
                        return Err(err(
                            line,
                            format!("column `{}`: expected a number, found `{field}`", names[j]),
                        ));
                    }
                };
                rows.push(v);
            }
            n += 1;
        }
        if n == 0 {
            return Err(err(None, "no samples (only a header row)".to_owned()));
        }
        let mut data = vec![0.0; k * n];
        for t in 0..n {
            for j in 0..k {
                data[j * n + t] = rows[t * k + j];
            }
        }
        Ok(SignalTable { names, n, data })
    }

    /// Builds a table from names and `[signal][t]` data; `None` if the shapes disagree or a
    /// table would be empty.
    pub fn new(names: Vec<String>, n: usize, data: Vec<f32>) -> Option<Self> {
        (n > 0 && !names.is_empty() && data.len() == names.len() * n).then_some(SignalTable {
            names,
            n,
            data,
        })
    }

    /// Column names, by signal index.
    pub fn names(&self) -> &[String] {
        &self.names
    }

    /// Samples per signal (≥ 1).
    pub fn len(&self) -> usize {
        self.n
    }

    /// Always false: a table has at least one sample.
    pub fn is_empty(&self) -> bool {
        false
    }

    /// The data, `[signal][t]`.
    pub fn data(&self) -> &[f32] {
        &self.data
    }

    /// Samples of signal `i`.
    pub fn signal(&self, i: usize) -> Option<&[f32]> {
        self.data.get(i * self.n..(i + 1) * self.n)
    }

    /// The table as the evaluator's signal matrix.
    pub fn signals(&self) -> Result<Signals<'_>, StlError> {
        Signals::new(&self.data, self.n)
    }
}

/// 1-based line numbers of records. The csv crate reports where a record's read began, which
/// is before any blank lines it skipped; this counts from the record's first character.
struct Lines<'a> {
    buf: &'a [u8],
    // Byte offset of the start of each line.
    starts: Vec<usize>,
}

impl<'a> Lines<'a> {
    fn new(buf: &'a [u8]) -> Self {
        let starts = std::iter::once(0)
            .chain(
                buf.iter()
                    .enumerate()
                    .filter(|(_, c)| **c == b'\n')
                    .map(|(i, _)| i + 1),
            )
            .collect();
        Lines { buf, starts }
    }

    /// The line of the first character at or after byte `b` that is not a line break.
    fn at(&self, b: u64) -> u64 {
        let mut b = usize::try_from(b).unwrap_or(usize::MAX).min(self.buf.len());
        while b < self.buf.len() && matches!(self.buf[b], b'\r' | b'\n') {
            b += 1;
        }
        let line = self.starts.partition_point(|&s| s <= b);
        line as u64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stores_signal_major_and_skips_blank_lines() {
        let t = SignalTable::from_reader("t.csv", &b" a , b\n1,2\n\n3, 4.5\r\n-5,6\n"[..]).unwrap();
        assert_eq!(t.names(), ["a", "b"]);
        assert_eq!(t.len(), 3);
        assert_eq!(t.data(), [1.0, 3.0, -5.0, 2.0, 4.5, 6.0]);
        assert_eq!(t.signal(1), Some(&[2.0, 4.5, 6.0][..]));
        let s = t.signals().unwrap();
        assert_eq!((s.count(), s.len()), (2, 3));
    }

    #[test]
    fn errors_cite_source_and_line() {
        let e = SignalTable::from_reader("s.csv", &b"a,b\n1,2\n\n3\n"[..]).unwrap_err();
        assert_eq!(e.to_string(), "s.csv:4: expected 2 fields, found 1");
        let e = SignalTable::from_reader("s.csv", &b"a,b\r\n1,2\r\n\r\n\r\n3\r\n"[..]).unwrap_err();
        assert_eq!(e.to_string(), "s.csv:5: expected 2 fields, found 1");
        let e = SignalTable::from_reader("s.csv", &b"a\n1e40\n"[..]).unwrap_err();
        assert_eq!(
            e.to_string(),
            "s.csv:2: column `a`: expected a finite number, found `1e40`"
        );
    }
}
