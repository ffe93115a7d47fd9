//! Reading an input text file (a scene file, a `--config` file) as a user
//! may hand it over: a folder, a file too large to be a scene, or a binary
//! file are refused with a reason before anything is parsed.

use std::path::Path;

/// [bytes] Largest input file read: 1 GiB, some 30 million triangles of
/// OBJ text (the committed `large` scene is 7.6 MB). A larger file is
/// refused before it is read.
pub const MAX_INPUT_FILE_BYTES: u64 = 1 << 30;

/// Why a text file could not be read.
#[derive(Debug)]
pub enum ReadError {
    /// Not there, not a file, too large, or unreadable.
    Io(String),
    /// Not UTF-8 text; `line` is the 1-based line of the first bad byte.
    NotText { line: usize },
}

impl std::fmt::Display for ReadError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ReadError::Io(message) => f.write_str(message),
            ReadError::NotText { line } => write!(
                f,
                "not a text file (the bytes on line {line} are not UTF-8)"
            ),
        }
    }
}

/// The text of the file at `path`, at most [`MAX_INPUT_FILE_BYTES`] long.
pub fn read_text(path: &Path) -> Result<String, ReadError> {
    let meta = std::fs::metadata(path).map_err(|e| ReadError::Io(e.to_string()))?;
    if meta.is_dir() {
        return Err(ReadError::Io("is a folder, not a file".into()));
    }
    if meta.len() > MAX_INPUT_FILE_BYTES {
        return Err(ReadError::Io(format!(
            "is {} MiB; input files larger than {} MiB are refused",
            meta.len() >> 20,
            MAX_INPUT_FILE_BYTES >> 20
        )));
    }
    let bytes = std::fs::read(path).map_err(|e| ReadError::Io(e.to_string()))?;
    text(bytes)
}

/// `bytes` as UTF-8 text, or the line of the first byte that is not.
pub fn text(bytes: Vec<u8>) -> Result<String, ReadError> {
    String::from_utf8(bytes).map_err(|e| {
        let valid = e.utf8_error().valid_up_to();
        let line = e.as_bytes()[..valid]
            .iter()
            .filter(|&&b| b == b'\n')
            .count()
            + 1;
        ReadError::NotText { line }
    })
}

/// The 1-based line of byte `offset` of `text`.
pub fn line_of(text: &str, offset: usize) -> usize {
    text.as_bytes()[..offset.min(text.len())]
        .iter()
        .filter(|&&b| b == b'\n')
        .count()
        + 1
}

/// A TOML error of `text`: its line, and its message with the key it
/// names where TOML's own message leaves it out (a duplicate key).
pub fn toml_error(text: &str, e: &toml::de::Error) -> (Option<usize>, String) {
    let line = e.span().map(|s| line_of(text, s.start));
    let mut message = e.message().trim_end().to_string();
    if message == "duplicate key"
        && let Some(key) = e.span().and_then(|s| text.get(s))
        && !key.trim().is_empty()
        && !key.contains('\n')
    {
        message = format!("duplicate key `{}`", key.trim());
    }
    (line, message)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn binary_bytes_name_their_line() {
        match text(b"ok\nstill ok\n\xff\xfe".to_vec()) {
            Err(ReadError::NotText { line }) => assert_eq!(line, 3),
            other => panic!("{other:?}"),
        }
        assert_eq!(text(b"fine".to_vec()).unwrap(), "fine");
        assert_eq!(line_of("a\nb\nc", 4), 3);
        assert_eq!(line_of("a", 99), 1);
    }

    #[test]
    fn a_duplicate_key_is_named() {
        let text = "seed = 1\n[image]\nwidth = 2\nwidth = 3\n";
        let e = text.parse::<toml::Table>().unwrap_err();
        assert_eq!(
            toml_error(text, &e),
            (Some(4), "duplicate key `width`".to_string())
        );
    }
}
