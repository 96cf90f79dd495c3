//! Reading the files a scene names (the scene itself, shaders, OBJ meshes, PNG textures)
//! with a byte limit per kind of file.
//!
//! The size a file system reports cannot be trusted for this: a device (`/dev/zero`), a
//! FIFO or a file still growing reports 0 or less than it yields. So the read itself
//! stops one byte past the limit, and a file that reaches it is an error, not an
//! allocation as large as memory. Each limit sits far above any real file of its kind
//! and below what the kind's later checks would accept anyway.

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
}

impl fmt::Display for FileError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            FileError::Io(e) => write!(f, "{e}"),
            FileError::TooLong { limit } => {
                write!(f, "the file is longer than the limit of {limit} bytes")
            }
            FileError::NotUtf8 => f.write_str("the file is not UTF-8 text"),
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

/// [`read`] as UTF-8 text.
pub fn read_text(path: &Path, limit: u64) -> Result<String, FileError> {
    String::from_utf8(read(path, limit)?).map_err(|_| FileError::NotUtf8)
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
}
