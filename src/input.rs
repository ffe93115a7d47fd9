//! Reading an input file (a scene file, a `--config` file, a report or an
//! image to compare) as a user may hand it over: every input goes through
//! [`read_bytes`], which reads regular files only (a folder, a named pipe,
//! a device or a socket is refused by name, without blocking on it) and at
//! most a given number of bytes, counted as they are read, so a file whose
//! size the filesystem does not know (`/proc`, a device swapped in after
//! the check) cannot make it read without end.

use std::io::Read;
use std::path::Path;

/// [bytes] Largest input file read: 1 GiB, some 30 million triangles of
/// OBJ text (the committed `large` scene is 7.6 MB). A larger file is
/// refused before it is read, or once that many bytes were read.
pub const MAX_INPUT_FILE_BYTES: u64 = 1 << 30;

/// The byte-order mark UTF-8 editors may put first in a file.
const BOM: char = '\u{feff}';

/// Why a text file could not be read.
#[derive(Debug)]
pub enum ReadError {
    /// Not there, not a regular file, too large, or unreadable.
    Io(String),
    /// Not UTF-8 text, or text with a byte-order mark past its start;
    /// `line` is the 1-based line of the first bad byte.
    NotText { line: usize, bom: bool },
}

impl std::fmt::Display for ReadError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ReadError::Io(message) => f.write_str(message),
            ReadError::NotText { line, bom: false } => write!(
                f,
                "not a text file (the bytes on line {line} are not UTF-8)"
            ),
            ReadError::NotText { line, bom: true } => write!(
                f,
                "a byte-order mark (U+FEFF) on line {line}: one is accepted only as the \
                 file's first character (were two files joined?)"
            ),
        }
    }
}

/// What a file that is not a regular file is, in words, or None for a
/// regular file.
fn not_regular(file_type: std::fs::FileType) -> Option<&'static str> {
    if file_type.is_file() {
        return None;
    }
    if file_type.is_dir() {
        return Some("a folder");
    }
    #[cfg(unix)]
    {
        use std::os::unix::fs::FileTypeExt;
        if file_type.is_fifo() {
            return Some("a named pipe");
        }
        if file_type.is_char_device() {
            return Some("a character device");
        }
        if file_type.is_block_device() {
            return Some("a block device");
        }
        if file_type.is_socket() {
            return Some("a socket");
        }
    }
    Some("not a regular file")
}

/// The refusal of a path that exists and is `what` (not a regular file).
pub fn not_regular_message(what: &str) -> String {
    if what == "a folder" {
        "is a folder, not a file".into()
    } else {
        format!("is {what}, not a regular file; pmsim reads and writes regular files only")
    }
}

/// Whether `path` exists and is not a regular file (following symbolic
/// links), and then what it is: outputs are refused over such a path.
pub fn existing_non_regular(path: &Path) -> Option<&'static str> {
    std::fs::metadata(path)
        .ok()
        .and_then(|m| not_regular(m.file_type()))
}

/// Open `path` for reading without blocking (a named pipe with no writer
/// would block a plain open), and check what was opened.
fn open_regular(path: &Path) -> Result<std::fs::File, ReadError> {
    let io = |e: std::io::Error| ReadError::Io(e.to_string());
    if let Some(what) = existing_non_regular(path) {
        return Err(ReadError::Io(not_regular_message(what)));
    }
    let mut options = std::fs::OpenOptions::new();
    options.read(true);
    #[cfg(unix)]
    {
        use std::os::unix::fs::OpenOptionsExt;
        options.custom_flags(libc::O_NONBLOCK);
    }
    let file = options.open(path).map_err(io)?;
    // The path may have changed between the check and the open.
    let meta = file.metadata().map_err(io)?;
    if let Some(what) = not_regular(meta.file_type()) {
        return Err(ReadError::Io(not_regular_message(what)));
    }
    Ok(file)
}

fn too_large(max_bytes: u64) -> ReadError {
    ReadError::Io(format!(
        "is larger than {}; input files larger than that are refused",
        human_bytes(max_bytes)
    ))
}

/// `bytes` in the largest whole unit: `1 GiB`, `64 MiB`, `512 bytes`.
pub fn human_bytes(bytes: u64) -> String {
    match bytes {
        b if b >= 1 << 30 && b % (1 << 30) == 0 => format!("{} GiB", b >> 30),
        b if b >= 1 << 20 => format!("{} MiB", b.div_ceil(1 << 20)),
        b if b >= 1 << 10 => format!("{} KiB", b.div_ceil(1 << 10)),
        b => format!("{b} bytes"),
    }
}

/// The bytes of the regular file at `path`, at most `max_bytes` of them:
/// the limit is checked against the file's size first and then against the
/// bytes actually read.
pub fn read_bytes(path: &Path, max_bytes: u64) -> Result<Vec<u8>, ReadError> {
    let file = open_regular(path)?;
    let length = file.metadata().map(|m| m.len()).unwrap_or(0);
    if length > max_bytes {
        return Err(too_large(max_bytes));
    }
    let mut bytes = Vec::with_capacity(length as usize);
    file.take(max_bytes + 1)
        .read_to_end(&mut bytes)
        .map_err(|e| ReadError::Io(e.to_string()))?;
    if bytes.len() as u64 > max_bytes {
        return Err(too_large(max_bytes));
    }
    Ok(bytes)
}

/// The text of the file at `path`, at most [`MAX_INPUT_FILE_BYTES`] long,
/// without the byte-order mark it may start with.
pub fn read_text(path: &Path) -> Result<String, ReadError> {
    text(read_bytes(path, MAX_INPUT_FILE_BYTES)?)
}

/// `bytes` as UTF-8 text without a leading byte-order mark, or the line of
/// the first byte that is not text (or of a byte-order mark past the start:
/// dropping it would hide a keyword behind it, keeping it would make the
/// line's first word unreadable).
pub fn text(bytes: Vec<u8>) -> Result<String, ReadError> {
    let mut text = String::from_utf8(bytes).map_err(|e| {
        let valid = e.utf8_error().valid_up_to();
        let line = e.as_bytes()[..valid]
            .iter()
            .filter(|&&b| b == b'\n')
            .count()
            + 1;
        ReadError::NotText { line, bom: false }
    })?;
    if text.starts_with(BOM) {
        text.drain(..BOM.len_utf8());
    }
    if let Some(offset) = text.find(BOM) {
        return Err(ReadError::NotText {
            line: line_of(&text, offset),
            bom: true,
        });
    }
    Ok(text)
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
            Err(ReadError::NotText { line, bom }) => assert_eq!((line, bom), (3, false)),
            other => panic!("{other:?}"),
        }
        assert_eq!(text(b"fine".to_vec()).unwrap(), "fine");
        assert_eq!(line_of("a\nb\nc", 4), 3);
        assert_eq!(line_of("a", 99), 1);
    }

    #[test]
    fn a_leading_byte_order_mark_is_dropped_and_a_later_one_named() {
        assert_eq!(
            text(b"\xef\xbb\xbfnewmtl a\n".to_vec()).unwrap(),
            "newmtl a\n"
        );
        match text(b"a\nb\n\xef\xbb\xbfnewmtl a\n".to_vec()) {
            Err(e @ ReadError::NotText { line: 3, bom: true }) => {
                assert!(e.to_string().contains("byte-order mark"), "{e}")
            }
            other => panic!("{other:?}"),
        }
    }

    #[cfg(unix)]
    #[test]
    fn devices_and_pipes_are_refused_by_name_and_the_cap_counts_bytes_read() {
        let refused = |path: &str| match read_bytes(Path::new(path), 1 << 20) {
            Err(ReadError::Io(m)) => m,
            other => panic!("{path}: {other:?}"),
        };
        assert!(refused("/dev/zero").contains("is a character device"));
        assert!(refused("/dev/null").contains("not a regular file"));
        assert!(refused("/").contains("is a folder"));
        let dir = std::env::temp_dir().join(format!("pmsim-input-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let fifo = dir.join("s.obj");
        let c = std::ffi::CString::new(fifo.to_str().unwrap()).unwrap();
        // SAFETY: mkfifo(3) with a valid path.
        assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
        // No writer: a blocking open would never return.
        assert!(refused(fifo.to_str().unwrap()).contains("is a named pipe"));
        std::fs::remove_dir_all(&dir).unwrap();
        // /proc files say they are empty; the cap holds on what is read.
        match read_bytes(Path::new("/proc/self/status"), 16) {
            Err(ReadError::Io(m)) => assert!(m.contains("larger than 16 bytes"), "{m}"),
            other => panic!("{other:?}"),
        }
        assert!(
            read_bytes(Path::new("/proc/self/status"), 1 << 20)
                .unwrap()
                .len()
                > 16
        );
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
