//! Where a scene's files are read from: the disk, or the copy embedded in the binary.

use std::path::Path;

use crate::error::Error;
use crate::input::{ReadError, read_text};

/// Where scene files come from: the disk, or the copy embedded in the binary.
pub(super) trait Source {
    fn read(&self, path: &Path) -> Result<String, ReadError>;
}

pub(super) struct Disk;

impl Source for Disk {
    fn read(&self, path: &Path) -> Result<String, ReadError> {
        read_text(path)
    }
}

pub(super) struct Embedded(pub(super) &'static [(&'static str, &'static str)]);

impl Source for Embedded {
    fn read(&self, path: &Path) -> Result<String, ReadError> {
        let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("");
        self.0
            .iter()
            .find(|(n, _)| *n == name)
            .map(|(_, text)| text.to_string())
            .ok_or_else(|| ReadError::Io("no such embedded file".into()))
    }
}

/// A file that could not be read: a binary file at the line of its first
/// bad byte, anything else as `what` (the line that named the file, if any).
pub(super) fn read_error(path: &Path, e: ReadError, what: impl FnOnce(String) -> Error) -> Error {
    match e {
        ReadError::NotText { line, .. } => Error::scene(path, Some(line), e.to_string()),
        ReadError::Io(message) => what(message),
    }
}
