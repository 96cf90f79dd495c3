//! Writing outputs whole or not at all, to where the user meant.
//!
//! A command plans its outputs before it starts work ([`plan`]): `-` is standard output; a
//! symlink is followed to where it points; a regular file (or a new name) gets a temporary
//! file created now beside its target, so a missing or read-only directory fails at once,
//! not after the render; a device, FIFO or socket is written in place (replacing
//! `/dev/null` with a regular file is never what `-o /dev/null` meant); a directory is
//! refused. [`Planned::distinct`] then refuses an output that is also one of the
//! command's inputs, or two outputs on one path. At the end [`Batch::commit`] writes
//! every temporary file and only then renames them over their targets, so a batch (the
//! files of `factor`, `tradeoff`) lands all together or not at all.
//!
//! The temporary files are named `.NAME.tmp-PID`. Until renamed they are listed where a
//! SIGINT, SIGTERM or SIGHUP handler finds them: an interrupted command removes them
//! before it dies ([`guard_signals`]), and an error or a panic removes them on drop.

use std::ffi::CString;
use std::fs::{File, OpenOptions};
use std::io::Write;
use std::os::unix::ffi::OsStrExt;
use std::os::unix::fs::FileTypeExt;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicPtr, Ordering};

use super::Failure;

/// Where an output goes.
#[derive(Debug)]
enum Sink {
    Stdout,
    /// A device, FIFO or socket: opened and written as it is.
    InPlace(PathBuf),
    /// A regular file or a new name: the temporary file, then a rename over `target`.
    Replace {
        target: PathBuf,
        tmp: TempFile,
    },
}

/// An output checked and prepared before the work that fills it.
#[derive(Debug)]
pub struct Planned {
    /// The path as the user gave it, for messages.
    shown: String,
    sink: Sink,
}

/// `path` checked and prepared (see the module doc). `-` is standard output.
pub fn plan(path: &str) -> Result<Planned, Failure> {
    let fail = |why: String| Failure::Error(format!("error: cannot write `{path}`: {why}"));
    if path == "-" {
        return Ok(Planned {
            shown: path.into(),
            sink: Sink::Stdout,
        });
    }
    if path.is_empty() {
        return Err(Failure::Usage("error: an output path is empty".into()));
    }
    if path.ends_with('/') {
        return Err(fail("it names a directory, not a file".into()));
    }
    let target = follow_links(Path::new(path)).map_err(fail)?;
    match std::fs::metadata(&target) {
        Ok(m) if m.is_dir() => return Err(fail("it is a directory".into())),
        Ok(m) if !m.is_file() => {
            let t = m.file_type();
            if t.is_char_device() || t.is_block_device() || t.is_fifo() || t.is_socket() {
                return Ok(Planned {
                    shown: path.into(),
                    sink: Sink::InPlace(target),
                });
            }
            return Err(fail("it is not a regular file".into()));
        }
        _ => {}
    }
    let dir = parent(&target);
    match std::fs::metadata(dir) {
        Ok(m) if m.is_dir() => {}
        Ok(_) => return Err(fail(format!("`{}` is not a directory", dir.display()))),
        Err(e) => return Err(fail(format!("no directory `{}` ({e})", dir.display()))),
    }
    let tmp = TempFile::create(&target)
        .map_err(|e| fail(format!("cannot create a file in `{}` ({e})", dir.display())))?;
    Ok(Planned {
        shown: path.into(),
        sink: Sink::Replace { target, tmp },
    })
}

/// `path`'s target after every symlink on the way (a dangling link names the file the
/// write will create), at most 40 links deep.
fn follow_links(path: &Path) -> Result<PathBuf, String> {
    let mut p = path.to_path_buf();
    for _ in 0..40 {
        match std::fs::symlink_metadata(&p) {
            Ok(m) if m.file_type().is_symlink() => {
                let to =
                    std::fs::read_link(&p).map_err(|e| format!("cannot read the link: {e}"))?;
                p = if to.is_absolute() {
                    to
                } else {
                    parent(&p).join(to)
                };
            }
            _ => return Ok(p),
        }
    }
    Err("too many levels of symbolic links".into())
}

fn parent(p: &Path) -> &Path {
    p.parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."))
}

/// The same file, when both exist (device and inode), or the same path once resolved.
fn same_file(a: &Path, b: &Path) -> bool {
    use std::os::unix::fs::MetadataExt;
    match (std::fs::metadata(a), std::fs::metadata(b)) {
        (Ok(x), Ok(y)) => x.dev() == y.dev() && x.ino() == y.ino(),
        _ => {
            let canon = |p: &Path| {
                std::fs::canonicalize(parent(p))
                    .map(|d| d.join(p.file_name().unwrap_or_default()))
                    .unwrap_or_else(|_| p.to_path_buf())
            };
            canon(a) == canon(b)
        }
    }
}

impl Planned {
    fn target(&self) -> Option<&Path> {
        match &self.sink {
            Sink::Stdout => None,
            Sink::InPlace(p) | Sink::Replace { target: p, .. } => Some(p),
        }
    }

    pub fn is_stdout(&self) -> bool {
        matches!(self.sink, Sink::Stdout)
    }

    /// Refuse, before any work, an output that is one of `inputs` (`-` there is standard
    /// input) or that two of `outputs` share. Devices such as `/dev/null` may be shared.
    pub fn distinct(outputs: &[&Planned], inputs: &[&str]) -> Result<(), Failure> {
        for (i, o) in outputs.iter().enumerate() {
            for other in &outputs[..i] {
                let both = match (o.target(), other.target()) {
                    (None, None) => true,
                    (Some(a), Some(b)) => !matches!(o.sink, Sink::InPlace(_)) && same_file(a, b),
                    _ => false,
                };
                if both {
                    return Err(Failure::Usage(format!(
                        "error: two outputs are the same file: `{}` and `{}`",
                        other.shown, o.shown
                    )));
                }
            }
            let Some(target) = o.target() else { continue };
            if matches!(o.sink, Sink::InPlace(_)) {
                continue;
            }
            if let Some(input) = inputs
                .iter()
                .find(|i| **i != "-" && same_file(target, Path::new(i)))
            {
                return Err(Failure::Usage(format!(
                    "error: the output `{}` is also an input (`{input}`): refusing to overwrite it",
                    o.shown
                )));
            }
        }
        Ok(())
    }

    /// Write `bytes` and put them in place.
    pub fn write(self, bytes: &[u8]) -> Result<(), Failure> {
        let mut batch = Batch::default();
        batch.add(self, bytes.to_vec());
        batch.commit()
    }
}

/// Outputs that land together: every temporary file written before any is renamed.
#[derive(Default)]
pub struct Batch {
    items: Vec<(Planned, Vec<u8>)>,
}

impl Batch {
    pub fn add(&mut self, out: Planned, bytes: Vec<u8>) {
        self.items.push((out, bytes));
    }

    /// Write every output; on the first failure nothing has been replaced (the temporary
    /// files are removed as the batch drops). The renames follow the writes: within one
    /// directory a rename only fails if the directory itself changes meanwhile.
    pub fn commit(self) -> Result<(), Failure> {
        let fail = |shown: &str, e: std::io::Error| {
            Failure::Error(format!("error: cannot write `{shown}`: {e}"))
        };
        // The temporary files first: a failure there leaves every target as it was.
        for (out, bytes) in &self.items {
            if let Sink::Replace { tmp, .. } = &out.sink {
                tmp.fill(bytes).map_err(|e| fail(&out.shown, e))?;
            }
        }
        for (out, bytes) in &self.items {
            match &out.sink {
                Sink::Replace { .. } => {}
                Sink::Stdout => {
                    let mut so = std::io::stdout().lock();
                    so.write_all(bytes)
                        .and_then(|()| so.flush())
                        .map_err(|e| fail("standard output", e))?;
                }
                Sink::InPlace(p) => OpenOptions::new()
                    .write(true)
                    .open(p)
                    .and_then(|mut f| f.write_all(bytes))
                    .map_err(|e| fail(&out.shown, e))?,
            }
        }
        for (out, _) in self.items {
            if let Sink::Replace { target, tmp } = out.sink {
                tmp.rename_over(&target).map_err(|e| fail(&out.shown, e))?;
            }
        }
        Ok(())
    }
}

/// Write `bytes` to `path` (planned now), or to standard output when there is none.
pub fn emit(path: Option<&str>, bytes: &[u8]) -> Result<(), Failure> {
    plan(path.unwrap_or("-"))?.write(bytes)
}

// ---------------------------------------------------------------------------------------
// Temporary files, and the signal handler that removes them.

/// A temporary file beside its target, removed on drop unless renamed over it.
#[derive(Debug)]
struct TempFile {
    path: PathBuf,
    file: File,
    slot: Option<usize>,
}

impl TempFile {
    fn create(target: &Path) -> std::io::Result<TempFile> {
        let name = target.file_name().unwrap_or_default().to_string_lossy();
        let path = parent(target).join(format!(".{name}.tmp-{}", std::process::id()));
        // Registered before it exists: a signal between the open and the registration
        // would otherwise leave the file behind (unlinking a name not yet made is harmless).
        let slot = register(&path);
        let file = OpenOptions::new()
            .write(true)
            .create(true)
            .truncate(true)
            .open(&path);
        match file {
            Ok(file) => Ok(TempFile { path, file, slot }),
            Err(e) => {
                unregister(slot);
                Err(e)
            }
        }
    }

    fn fill(&self, bytes: &[u8]) -> std::io::Result<()> {
        let mut f = &self.file;
        f.write_all(bytes)?;
        f.sync_all()
    }

    fn rename_over(self, target: &Path) -> std::io::Result<()> {
        std::fs::rename(&self.path, target)?;
        unregister(self.slot);
        // Renamed: nothing left for drop to remove.
        std::mem::forget(self);
        Ok(())
    }
}

impl Drop for TempFile {
    fn drop(&mut self) {
        unregister(self.slot);
        let _ = std::fs::remove_file(&self.path);
    }
}

/// Temporary files the signal handler removes: NUL-terminated paths, leaked (a command
/// makes a handful), or null. Fixed slots, so the handler reads them without a lock.
const SLOTS: usize = 64;
static PENDING: [AtomicPtr<libc::c_char>; SLOTS] =
    [const { AtomicPtr::new(std::ptr::null_mut()) }; SLOTS];

fn register(path: &Path) -> Option<usize> {
    let c = CString::new(path.as_os_str().as_bytes()).ok()?;
    let p = c.into_raw();
    for (i, slot) in PENDING.iter().enumerate() {
        if slot
            .compare_exchange(std::ptr::null_mut(), p, Ordering::AcqRel, Ordering::Acquire)
            .is_ok()
        {
            return Some(i);
        }
    }
    // All slots taken: the file is still removed on drop, just not on a signal.
    // SAFETY: `p` came from `CString::into_raw` above and was not shared.
    drop(unsafe { CString::from_raw(p) });
    None
}

fn unregister(slot: Option<usize>) {
    if let Some(i) = slot {
        // The string is leaked rather than freed: the handler may be reading it.
        PENDING[i].store(std::ptr::null_mut(), Ordering::Release);
    }
}

extern "C" fn remove_pending_and_die(sig: libc::c_int) {
    for slot in &PENDING {
        let p = slot.load(Ordering::Acquire);
        if !p.is_null() {
            // SAFETY: a non-null slot holds a leaked, NUL-terminated CString; unlink is
            // async-signal-safe.
            unsafe { libc::unlink(p) };
        }
    }
    // SAFETY: signal and raise are async-signal-safe; the default action ends the
    // process with the signal, as if no handler had been installed.
    unsafe {
        libc::signal(sig, libc::SIG_DFL);
        libc::raise(sig);
    }
}

/// Remove pending temporary files when SIGINT, SIGTERM or SIGHUP ends the process.
pub fn guard_signals() {
    for sig in [libc::SIGINT, libc::SIGTERM, libc::SIGHUP] {
        // SAFETY: the handler only calls async-signal-safe functions (see above).
        unsafe {
            libc::signal(
                sig,
                remove_pending_and_die as *const () as libc::sighandler_t,
            );
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dir() -> PathBuf {
        let d = std::env::temp_dir().join(format!("texshade-output-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn a_regular_file_is_replaced_whole_and_no_temporary_remains() {
        let d = dir().join("replace");
        std::fs::create_dir_all(&d).unwrap();
        let t = d.join("out.txt");
        std::fs::write(&t, "old").unwrap();
        let p = plan(t.to_str().unwrap()).unwrap();
        // Planned: the temporary exists, the target is untouched.
        assert_eq!(std::fs::read_dir(&d).unwrap().count(), 2);
        assert_eq!(std::fs::read_to_string(&t).unwrap(), "old");
        p.write(b"new").unwrap();
        assert_eq!(std::fs::read_to_string(&t).unwrap(), "new");
        assert_eq!(std::fs::read_dir(&d).unwrap().count(), 1);
    }

    #[test]
    fn a_dropped_plan_leaves_nothing() {
        let d = dir().join("dropped");
        std::fs::create_dir_all(&d).unwrap();
        drop(plan(d.join("x.png").to_str().unwrap()).unwrap());
        assert_eq!(std::fs::read_dir(&d).unwrap().count(), 0);
    }

    #[test]
    fn a_symlink_is_followed_and_stays_a_link() {
        let d = dir().join("link");
        std::fs::create_dir_all(&d).unwrap();
        let real = d.join("real.txt");
        let link = d.join("link.txt");
        let _ = std::fs::remove_file(&link);
        std::fs::write(&real, "old").unwrap();
        std::os::unix::fs::symlink("real.txt", &link).unwrap();
        plan(link.to_str().unwrap()).unwrap().write(b"new").unwrap();
        assert!(std::fs::symlink_metadata(&link)
            .unwrap()
            .file_type()
            .is_symlink());
        assert_eq!(std::fs::read_to_string(&real).unwrap(), "new");
    }

    #[test]
    fn a_device_is_written_in_place() {
        plan("/dev/null").unwrap().write(b"gone").unwrap();
        let m = std::fs::metadata("/dev/null").unwrap();
        assert!(m.file_type().is_char_device());
    }

    #[test]
    fn bad_targets_are_refused_before_any_work_with_the_reason() {
        let msg = |p: &str| plan(p).unwrap_err().to_string();
        assert!(msg("/nonexistent-texshade/x.png").contains("no directory `/nonexistent-texshade`"));
        let d = dir();
        assert!(msg(d.to_str().unwrap()).contains("it is a directory"));
        assert!(msg(&format!("{}/", d.display())).contains("names a directory"));
    }

    #[test]
    fn outputs_that_are_inputs_or_each_other_are_refused() {
        let d = dir().join("distinct");
        std::fs::create_dir_all(&d).unwrap();
        let input = d.join("s.tsh");
        std::fs::write(&input, "x").unwrap();
        let i = input.to_str().unwrap();
        let o = plan(i).unwrap();
        let e = Planned::distinct(&[&o], &[i]).unwrap_err().to_string();
        assert!(e.contains("is also an input"), "{e}");
        // The same file by another name.
        let other = format!("{}/../distinct/s.tsh", d.display());
        let e = Planned::distinct(&[&o], &[&other]).unwrap_err().to_string();
        assert!(e.contains("is also an input"), "{e}");
        let a = plan(d.join("a.png").to_str().unwrap()).unwrap();
        let b = plan(&format!("{}/./a.png", d.display())).unwrap();
        let e = Planned::distinct(&[&a, &b], &[]).unwrap_err().to_string();
        assert!(e.contains("two outputs are the same file"), "{e}");
        let (s1, s2) = (plan("-").unwrap(), plan("-").unwrap());
        assert!(Planned::distinct(&[&s1, &s2], &[]).is_err());
        let (n1, n2) = (plan("/dev/null").unwrap(), plan("/dev/null").unwrap());
        Planned::distinct(&[&n1, &n2], &["/dev/null"]).unwrap();
    }

    #[test]
    fn a_batch_that_fails_replaces_nothing() {
        let d = dir().join("batch");
        std::fs::create_dir_all(&d).unwrap();
        let a = d.join("a.txt");
        std::fs::write(&a, "old").unwrap();
        let mut batch = Batch::default();
        batch.add(plan(a.to_str().unwrap()).unwrap(), b"new".to_vec());
        // /dev/full fails every write.
        batch.add(plan("/dev/full").unwrap(), b"x".to_vec());
        assert!(batch.commit().is_err());
        assert_eq!(std::fs::read_to_string(&a).unwrap(), "old");
        assert_eq!(std::fs::read_dir(&d).unwrap().count(), 1);
    }
}
