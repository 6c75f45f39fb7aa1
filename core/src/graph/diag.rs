//! Diagnostics that name the file, line, column and key of a problem in a graph file.

use std::fmt;
use std::ops::Range;
use std::path::{Path, PathBuf};

/// Whether a diagnostic fails the check (`Error`) or is only printed (`Warning`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Severity {
    /// The graph is refused: loading, `gradeflow check` and `gradeflow run` fail.
    Error,
    /// Reported, but the graph still loads and runs.
    Warning,
}

/// One problem in a graph file, printed as ``file:line:column: error: `key`: message``.
#[derive(Debug, Clone)]
pub struct Diagnostic {
    /// Whether the problem refuses the graph.
    pub severity: Severity,
    /// The graph file the problem is in.
    pub file: PathBuf,
    /// 1-based line and column; `None` for a value no file spells (set by the edit API).
    pub position: Option<(usize, usize)>,
    /// Dotted path of the offending key, e.g. `node.fft.inputs.frame`.
    pub key: String,
    /// What is wrong, without the location (which `Display` prefixes).
    pub message: String,
}

impl fmt::Display for Diagnostic {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let level = match self.severity {
            Severity::Error => "error",
            Severity::Warning => "warning",
        };
        write!(f, "{}", self.file.display())?;
        if let Some((line, column)) = self.position {
            write!(f, ":{line}:{column}")?;
        }
        write!(f, ": {level}: `{}`: {}", self.key, self.message)
    }
}

/// All problems found in one graph file; `Display` prints one per line.
#[derive(Debug, Clone, Default)]
pub struct Diagnostics(pub Vec<Diagnostic>);

impl Diagnostics {
    /// The diagnostics that refuse the graph, warnings left out.
    pub fn errors(&self) -> impl Iterator<Item = &Diagnostic> {
        self.0.iter().filter(|d| d.severity == Severity::Error)
    }

    /// Whether any diagnostic refuses the graph.
    pub fn has_errors(&self) -> bool {
        self.errors().next().is_some()
    }
}

impl fmt::Display for Diagnostics {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, d) in self.0.iter().enumerate() {
            if i > 0 {
                writeln!(f)?;
            }
            write!(f, "{d}")?;
        }
        Ok(())
    }
}

impl std::error::Error for Diagnostics {}

/// Collects diagnostics against one source text, turning byte spans into lines and columns.
pub struct Reporter<'a> {
    file: &'a Path,
    source: &'a str,
    /// What has been reported so far, in order.
    pub out: Diagnostics,
}

impl<'a> Reporter<'a> {
    /// A reporter for `source`, the text of graph file `file`.
    pub fn new(file: &'a Path, source: &'a str) -> Self {
        Reporter {
            file,
            source,
            out: Diagnostics::default(),
        }
    }

    /// Report an error at `span` (a byte range of the source; `None` for an edited value).
    pub fn error(
        &mut self,
        span: impl Into<Option<Range<usize>>>,
        key: impl Into<String>,
        message: impl Into<String>,
    ) {
        self.push(Severity::Error, span.into(), key.into(), message.into());
    }

    /// Report a warning at `span` (a byte range of the source; `None` for an edited value).
    pub fn warning(
        &mut self,
        span: impl Into<Option<Range<usize>>>,
        key: impl Into<String>,
        message: impl Into<String>,
    ) {
        self.push(Severity::Warning, span.into(), key.into(), message.into());
    }

    fn push(
        &mut self,
        severity: Severity,
        span: Option<Range<usize>>,
        key: String,
        message: String,
    ) {
        self.out.0.push(Diagnostic {
            severity,
            file: self.file.to_path_buf(),
            position: span.map(|s| line_col(self.source, s.start)),
            key,
            message,
        });
    }
}

/// 1-based line and column of a byte offset (clamped to the text).
pub fn line_col(source: &str, offset: usize) -> (usize, usize) {
    let mut offset = offset.min(source.len());
    while !source.is_char_boundary(offset) {
        offset -= 1;
    }
    let before = &source[..offset];
    let line = before.matches('\n').count() + 1;
    let column = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    (line, column)
}

#[cfg(test)]
mod tests {
    use super::line_col;

    #[test]
    fn offsets_map_to_lines_and_columns() {
        let s = "a = 1\nbb = 2\n";
        assert_eq!(line_col(s, 0), (1, 1));
        assert_eq!(line_col(s, 6), (2, 1));
        assert_eq!(line_col(s, 8), (2, 3));
        assert_eq!(line_col(s, 999), (3, 1));
    }
}
