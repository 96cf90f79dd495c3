//! Reading the files a scene names (the scene itself, shaders, OBJ meshes, PNG textures)
//! with a byte limit per kind of file.
//!
//! The size a file system reports cannot be trusted for this: a device (`/dev/zero`), a
//! FIFO or a file still growing reports 0 or less than it yields. So the read itself
//! stops one byte past the limit, and a file that reaches it is an error, not an
//! allocation as large as memory. Each limit sits far above any real file of its kind
//! and below what the kind's later checks would accept anyway.
//!
//! A limit caps what a wrong file costs, but a limit of hundreds of megabytes is still
//! hundreds of megabytes of `/dev/zero`. So text is checked while it is read: a NUL byte
//! or a byte sequence that is not UTF-8 ends the read at the chunk that holds it
//! ([`read_text`]); and a binary format with a header reads the header first and takes
//! its limit from it ([`read_with_header`]: a PNG's from its dimensions).

use std::fmt;
use std::fs::File;
use std::io::Read;
use std::path::Path;
use std::sync::Arc;

/// A scene file (explicit `triangles` meshes can be long).
pub const MAX_SCENE_BYTES: u64 = 256 * 1024 * 1024;
/// A shader file (the largest of tests/shaders is under 2 KB).
pub const MAX_SHADER_BYTES: u64 = 16 * 1024 * 1024;
/// The largest texel count of a texture, loaded or procedural ([`crate::texture`] enforces
/// it before any allocation; defined here, below the textures, since it bounds a PNG file).
pub const MAX_TEXTURE_TEXELS: u64 = 64 * 1024 * 1024;
/// A PNG texture file: what the decoder may allocate for the largest texture
/// ([`MAX_TEXTURE_TEXELS`] at 8 bytes a texel, 16-bit RGBA), so that even a stored,
/// uncompressed image of that size fits.
pub const MAX_PNG_BYTES: u64 = MAX_TEXTURE_TEXELS * 8;

/// A machine or multitexture target description (a few dozen TOML lines).
pub const MAX_DESCRIPTION_BYTES: u64 = 1024 * 1024;

/// Why a file could not be read. It does not name the file: the caller names it and says
/// what it is.
#[derive(Clone, Debug)]
pub enum FileError {
    /// Opening or reading failed (shared, so that errors holding it stay `Clone`).
    Io(Arc<std::io::Error>),
    /// The file reached the limit of its kind.
    TooLong { limit: u64 },
    /// [`read_text`]: the bytes are not UTF-8.
    NotUtf8,
    /// [`read_text`]: a NUL byte, which no text file holds.
    Nul,
    /// [`read_with_header`]: the header refused the file (not of its kind, too large).
    Header(String),
}

impl fmt::Display for FileError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            FileError::Io(e) => write!(f, "{e}"),
            FileError::TooLong { limit } => {
                write!(f, "the file is longer than the limit of {limit} bytes")
            }
            FileError::NotUtf8 => f.write_str("the file is not UTF-8 text"),
            FileError::Nul => f.write_str("the file holds a NUL byte: it is not text"),
            FileError::Header(why) => f.write_str(why),
        }
    }
}

impl std::error::Error for FileError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            FileError::Io(e) => Some(e.as_ref()),
            _ => None,
        }
    }
}

impl From<std::io::Error> for FileError {
    fn from(e: std::io::Error) -> FileError {
        FileError::Io(Arc::new(e))
    }
}

/// The bytes of `path`, if there are at most `limit` of them.
pub fn read(path: &Path, limit: u64) -> Result<Vec<u8>, FileError> {
    let file = File::open(path)?;
    let mut bytes = Vec::new();
    file.take(limit.saturating_add(1)).read_to_end(&mut bytes)?;
    if bytes.len() as u64 > limit {
        return Err(FileError::TooLong { limit });
    }
    Ok(bytes)
}

/// Bytes read at a time by the checked reads.
const CHUNK: usize = 64 * 1024;

/// [`read`] as UTF-8 text, stopped at the first chunk holding a NUL byte or bytes that
/// are not UTF-8 (`/dev/zero` costs one chunk, not the limit).
pub fn read_text(path: &Path, limit: u64) -> Result<String, FileError> {
    let bytes = read_text_bytes(File::open(path)?, limit)?;
    // Checked chunk by chunk while reading.
    String::from_utf8(bytes).map_err(|_| FileError::NotUtf8)
}

/// [`read_text`]'s checks over `source`: the bytes, valid UTF-8 without a NUL.
pub fn read_text_bytes(source: impl Read, limit: u64) -> Result<Vec<u8>, FileError> {
    let mut source = source.take(limit.saturating_add(1));
    let mut bytes = Vec::new();
    // Bytes before `valid` are checked; a sequence cut by a chunk's end waits for the next.
    let mut valid = 0;
    loop {
        let start = bytes.len();
        bytes.resize(start + CHUNK, 0);
        let n = read_some(&mut source, &mut bytes[start..])?;
        bytes.truncate(start + n);
        if bytes.len() as u64 > limit {
            return Err(FileError::TooLong { limit });
        }
        if bytes[start..].contains(&0) {
            return Err(FileError::Nul);
        }
        match std::str::from_utf8(&bytes[valid..]) {
            Ok(_) => valid = bytes.len(),
            Err(e) if e.error_len().is_none() && n > 0 => valid += e.valid_up_to(),
            Err(_) => return Err(FileError::NotUtf8),
        }
        if n == 0 {
            return Ok(bytes);
        }
    }
}

/// Fill as much of `buf` as the source gives before it ends (0 at its end).
fn read_some(source: &mut impl Read, buf: &mut [u8]) -> std::io::Result<usize> {
    let mut filled = 0;
    while filled < buf.len() {
        match source.read(&mut buf[filled..]) {
            Ok(0) => break,
            Ok(k) => filled += k,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(filled)
}

/// The bytes of `path` whose first `header` bytes (fewer if the file is shorter) decide
/// its limit: `limit_of` returns the most bytes the whole file may have, or why the file
/// is refused. The rest is read only up to that limit.
pub fn read_with_header(
    path: &Path,
    header: usize,
    limit_of: impl FnOnce(&[u8]) -> Result<u64, String>,
) -> Result<Vec<u8>, FileError> {
    let mut file = File::open(path)?;
    let mut bytes = vec![0; header];
    let n = read_some(&mut file, &mut bytes)?;
    bytes.truncate(n);
    let limit = limit_of(&bytes).map_err(FileError::Header)?;
    let rest = limit.saturating_sub(bytes.len() as u64);
    file.take(rest.saturating_add(1)).read_to_end(&mut bytes)?;
    if bytes.len() as u64 > limit {
        return Err(FileError::TooLong { limit });
    }
    Ok(bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_file_at_the_limit_reads_and_one_past_it_is_refused() {
        let dir = std::env::temp_dir().join(format!("texshade-file-limit-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("five");
        std::fs::write(&path, b"12345").unwrap();
        assert_eq!(read(&path, 5).unwrap(), b"12345");
        assert!(read(&path, 4)
            .unwrap_err()
            .to_string()
            .contains("limit of 4 bytes"));
        std::fs::write(&path, [0xff, 0xfe]).unwrap();
        assert!(matches!(read_text(&path, 5), Err(FileError::NotUtf8)));
        assert!(read(&dir.join("missing"), 5).is_err());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn text_reads_stop_at_the_first_bad_chunk() {
        // An endless source of zeros is refused after one chunk, not at the limit.
        let zeros = std::io::repeat(0).take(u64::MAX);
        assert!(matches!(
            read_text_bytes(zeros, 1 << 40),
            Err(FileError::Nul)
        ));
        let junk = std::io::repeat(0xff);
        assert!(matches!(
            read_text_bytes(junk, 1 << 40),
            Err(FileError::NotUtf8)
        ));
        // A multi-byte character split across chunks is text.
        let mut text = "a".repeat(CHUNK - 1).into_bytes();
        text.extend("é and more".as_bytes());
        assert_eq!(read_text_bytes(&text[..], 1 << 20).unwrap(), text);
        // A sequence cut off at the end of the file is not.
        let cut = &"é".as_bytes()[..1];
        assert!(matches!(read_text_bytes(cut, 10), Err(FileError::NotUtf8)));
        assert!(matches!(
            read_text_bytes(&b"12345"[..], 4),
            Err(FileError::TooLong { limit: 4 })
        ));
    }

    #[cfg(unix)]
    #[test]
    fn a_header_sets_the_limit_of_the_rest() {
        let limit = |h: &[u8]| {
            if h.starts_with(b"\0\0") {
                Err("starts with zeros".to_string())
            } else {
                Ok(4)
            }
        };
        let e = read_with_header(Path::new("/dev/zero"), 8, limit).unwrap_err();
        assert!(e.to_string().contains("starts with zeros"), "{e}");
        let dir = std::env::temp_dir().join(format!("texshade-header-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("f");
        std::fs::write(&path, b"abcd").unwrap();
        assert_eq!(read_with_header(&path, 2, limit).unwrap(), b"abcd");
        std::fs::write(&path, b"abcde").unwrap();
        assert!(matches!(
            read_with_header(&path, 2, limit),
            Err(FileError::TooLong { limit: 4 })
        ));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
