//! Writing output files whole or not at all: into a temporary file beside the target,
//! then renamed over it, so a failure never leaves a half-written file.

use std::io::Write;
use std::path::Path;

use super::Failure;

pub fn write_atomic(path: &str, bytes: &[u8]) -> Result<(), Failure> {
    let target = Path::new(path);
    let dir = target
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let name = target
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .ok_or_else(|| Failure::Error(format!("error: `{path}` is not a file name")))?;
    let tmp = dir.join(format!(".{name}.{}.tmp", std::process::id()));
    let result = std::fs::File::create(&tmp)
        .and_then(|mut f| {
            f.write_all(bytes)?;
            f.sync_all()
        })
        .and_then(|()| std::fs::rename(&tmp, target));
    result.map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        Failure::Error(format!("error: cannot write `{path}`: {e}"))
    })
}

/// Write `text` to `path`, or to standard output when there is none.
pub fn emit(path: Option<&str>, bytes: &[u8]) -> Result<(), Failure> {
    match path {
        Some(p) => write_atomic(p, bytes),
        None => std::io::stdout()
            .write_all(bytes)
            .map_err(|e| Failure::Error(format!("error: cannot write standard output: {e}"))),
    }
}
