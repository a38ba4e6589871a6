//! One error for every importer: where in the file (a line and a column for text formats, a
//! byte offset and a parameter for C3D) and what is wrong there.

use std::fmt;

/// Where in a take an error is.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Location {
    /// The file as a whole.
    File,
    /// A text file's 1-based line and, where known, 1-based column (the cell, for CSV and TSV).
    Line { line: u64, column: Option<u64> },
    /// A binary file's byte offset and, where known, the parameter being read (`POINT:LABELS`).
    Byte { offset: u64, parameter: Option<String> },
}

/// A take that cannot be read (or cannot be read as asked).
#[derive(Debug, thiserror::Error)]
pub struct ImportError {
    pub file: String,
    pub at: Location,
    pub message: String,
}

impl fmt::Display for ImportError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match &self.at {
            Location::File => write!(f, "{}: {}", self.file, self.message),
            Location::Line { line, column: Some(column) } => {
                write!(f, "{}:{line}:{column}: {}", self.file, self.message)
            }
            Location::Line { line, column: None } => write!(f, "{}:{line}: {}", self.file, self.message),
            Location::Byte { offset, parameter: Some(p) } => {
                write!(f, "{}: byte {offset} (parameter {p}): {}", self.file, self.message)
            }
            Location::Byte { offset, parameter: None } => write!(f, "{}: byte {offset}: {}", self.file, self.message),
        }
    }
}

impl ImportError {
    pub fn file(file: &str, message: impl Into<String>) -> Self {
        Self { file: file.to_string(), at: Location::File, message: message.into() }
    }

    pub fn line(file: &str, line: u64, column: Option<u64>, message: impl Into<String>) -> Self {
        Self { file: file.to_string(), at: Location::Line { line, column }, message: message.into() }
    }

    pub fn byte(file: &str, offset: u64, parameter: Option<&str>, message: impl Into<String>) -> Self {
        Self {
            file: file.to_string(),
            at: Location::Byte { offset, parameter: parameter.map(str::to_string) },
            message: message.into(),
        }
    }

    pub fn io(file: &str, error: &std::io::Error) -> Self {
        Self::file(file, format!("cannot read: {error}"))
    }
}
