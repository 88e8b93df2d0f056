//! File-system rules for every file fbilc reads or writes.
//!
//! - **Reading**: only regular files (symlinks to them are followed), checked
//!   before and after opening, so a FIFO, a device or a directory is refused
//!   instead of blocking or streaming for ever; at most a documented number
//!   of bytes is read ([`CONFIG_CAP`], [`STATE_CAP`], a trial's cap from its
//!   `N`), and the text must be UTF-8.
//! - **Writing**: a target must be absent or a regular file, never a
//!   symlink, device, FIFO or directory. The bytes go to a temporary file
//!   with a unique name, created exclusively (`O_CREAT | O_EXCL`, which never
//!   follows a symlink) in the target's folder; it is fsynced, renamed over
//!   the target and the folder is fsynced. On any failure the temporary file
//!   is removed and the target is untouched.

use anyhow::{bail, Context, Result};
use std::fs::{self, File, OpenOptions};
use std::io::Write;
use std::os::unix::fs::{MetadataExt, OpenOptionsExt};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

/// The largest state file read: 2 GiB (five signals of N = 10^7 samples).
pub const STATE_CAP: u64 = 2 << 30;

pub use fbilc_config::read::{kind, read_text, CONFIG_CAP};

/// Errors unless `path` is absent or a regular file (not a symlink).
pub fn check_write_target(path: &Path, what: &str) -> Result<()> {
    match fs::symlink_metadata(path) {
        Ok(m) if m.file_type().is_file() => Ok(()),
        Ok(m) => bail!(
            "{what} {} is {}: fbilc writes only regular files (remove it or choose another path)",
            path.display(),
            kind(&m)
        ),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
        Err(e) => Err(e).with_context(|| format!("cannot inspect {what} {}", path.display())),
    }
}

/// True when `a` and `b` exist and are the same file (device and inode).
pub fn same_file(a: &Path, b: &Path) -> bool {
    match (fs::metadata(a), fs::metadata(b)) {
        (Ok(x), Ok(y)) => x.dev() == y.dev() && x.ino() == y.ino(),
        _ => false,
    }
}

pub use fbilc_config::read::parent_of;

/// Test hook: `FBILC_FAIL_BEFORE_RENAME=1` makes every atomic write stop
/// after the temporary file is written and synced, as a crash would.
fn fail_before_rename() -> bool {
    std::env::var_os("FBILC_FAIL_BEFORE_RENAME").is_some_and(|v| v == "1")
}

/// Removes the temporary file unless disarmed.
struct TempGuard(Option<PathBuf>);

impl Drop for TempGuard {
    fn drop(&mut self) {
        if let Some(p) = self.0.take() {
            let _ = fs::remove_file(p);
        }
    }
}

/// The name prefix of fbilc's temporary files (`.NAME.fbilc-tmp.*`).
pub fn temp_prefix(name: &str) -> String {
    format!(".{name}.fbilc-tmp.")
}

fn create_temp(dir: &Path, name: &str) -> Result<(File, PathBuf)> {
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let pid = std::process::id();
    for _ in 0..64 {
        let nanos = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.subsec_nanos());
        let k = COUNTER.fetch_add(1, Ordering::Relaxed);
        let tmp = dir.join(format!("{}{pid}.{k}.{nanos}", temp_prefix(name)));
        match OpenOptions::new()
            .write(true)
            .create_new(true)
            .mode(0o644)
            .open(&tmp)
        {
            Ok(f) => return Ok((f, tmp)),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
            Err(e) => {
                return Err(e).with_context(|| format!("cannot create {}", tmp.display()));
            }
        }
    }
    bail!("cannot create a unique temporary file in {}", dir.display())
}

/// Writes `bytes` to `path` atomically (see the module docs).
pub fn atomic_write(path: &Path, bytes: &[u8], what: &str) -> Result<()> {
    atomic_write_with(path, what, |w| w.write_all(bytes).map_err(Into::into))
}

/// Writes `path` atomically from `fill`, which streams the contents into a
/// buffered writer on the temporary file: a long trial's CSV of hundreds of
/// megabytes is never held in memory. The same guarantees as
/// [`atomic_write`]: on any error (of `fill` too) the temporary file is
/// removed and `path` keeps its old contents.
pub fn atomic_write_with(
    path: &Path,
    what: &str,
    fill: impl FnOnce(&mut dyn Write) -> Result<()>,
) -> Result<()> {
    stage(path, what, fill)?.commit()
}

/// Writes several files as one: every target is checked, then every
/// temporary file is written and synced, and only then are they renamed
/// over their targets. A failure before the renames (a bad target, a full
/// disk) leaves every target as it was; a command whose files belong
/// together (a state and the feedforward it proposes) writes them so.
pub fn write_all(files: &[(&Path, &[u8], &str)]) -> Result<()> {
    for (path, _, what) in files {
        check_write_target(path, what)?;
    }
    let staged = files
        .iter()
        .map(|(path, bytes, what)| stage(path, what, |w| w.write_all(bytes).map_err(Into::into)))
        .collect::<Result<Vec<_>>>()?;
    for s in staged {
        s.commit()?;
    }
    Ok(())
}

/// A written and synced temporary file waiting to replace its target
/// ([`Staged::commit`]); dropped uncommitted, it is removed.
pub struct Staged {
    tmp: PathBuf,
    path: PathBuf,
    guard: TempGuard,
}

/// Writes the temporary file of `path` from `fill` (the first half of an
/// atomic write).
pub fn stage(
    path: &Path,
    what: &str,
    fill: impl FnOnce(&mut dyn Write) -> Result<()>,
) -> Result<Staged> {
    check_write_target(path, what)?;
    let dir = parent_of(path);
    let name = path
        .file_name()
        .ok_or_else(|| anyhow::anyhow!("{what} {}: not a file path", path.display()))?
        .to_string_lossy()
        .into_owned();
    let (f, tmp) = create_temp(dir, &name)?;
    let guard = TempGuard(Some(tmp.clone()));
    let mut w = std::io::BufWriter::with_capacity(1 << 20, f);
    fill(&mut w).with_context(|| format!("cannot write {}", tmp.display()))?;
    let f = w
        .into_inner()
        .map_err(|e| e.into_error())
        .with_context(|| format!("cannot write {}", tmp.display()))?;
    f.sync_all()
        .with_context(|| format!("cannot write {}", tmp.display()))?;
    Ok(Staged {
        tmp,
        path: path.to_path_buf(),
        guard,
    })
}

impl Staged {
    /// Renames the temporary file over its target and syncs the folder.
    pub fn commit(mut self) -> Result<()> {
        let (tmp, path) = (&self.tmp, &self.path);
        if fail_before_rename() {
            bail!(
                "injected failure before renaming {} (FBILC_FAIL_BEFORE_RENAME)",
                tmp.display()
            );
        }
        // The target may have been replaced since it was checked.
        check_write_target(path, "output file")?;
        fs::rename(tmp, path)
            .with_context(|| format!("cannot rename {} to {}", tmp.display(), path.display()))?;
        self.guard.0 = None;
        let dir = parent_of(path);
        File::open(dir)
            .and_then(|d| d.sync_all())
            .with_context(|| format!("cannot sync folder {}", dir.display()))?;
        Ok(())
    }
}

/// Removes fbilc's temporary files for `name` left in `dir` by a process
/// that was killed mid-write. Call only while holding the folder's lock.
pub fn remove_stale_temps(dir: &Path, name: &str) {
    let prefix = temp_prefix(name);
    if let Ok(entries) = fs::read_dir(dir) {
        for e in entries.flatten() {
            let is_ours = e.file_name().to_string_lossy().starts_with(&prefix);
            let is_file = e.file_type().is_ok_and(|t| t.is_file());
            if is_ours && is_file {
                let _ = fs::remove_file(e.path());
            }
        }
    }
}

/// An exclusive OS lock (`flock`) on a folder's `lock` file. The kernel
/// releases it when the process ends, however it ends, so a lock is never
/// stale; the file itself stays (it holds nothing).
pub struct Lock {
    _file: File,
}

/// The lock file's name in a state folder.
pub const LOCK_FILE: &str = "lock";

impl Lock {
    /// Takes the lock of `dir` without waiting; errors if another process
    /// holds it.
    pub fn acquire(dir: &Path) -> Result<Lock> {
        let path = dir.join(LOCK_FILE);
        check_write_target(&path, "lock file")?;
        let file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .mode(0o644)
            .custom_flags(libc::O_NOFOLLOW)
            .open(&path)
            .with_context(|| format!("cannot open lock file {}", path.display()))?;
        match file.try_lock() {
            Ok(()) => Ok(Lock { _file: file }),
            Err(std::fs::TryLockError::WouldBlock) => bail!(
                "state {} is locked by another fbilc process (lock {}); wait for it to finish",
                dir.display(),
                path.display()
            ),
            Err(std::fs::TryLockError::Error(e)) => {
                Err(e).with_context(|| format!("cannot lock {}", path.display()))
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A streaming write that fails midway leaves the target as it was and
    /// no temporary file behind; one that succeeds replaces it whole.
    #[test]
    fn a_failed_streaming_write_changes_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("out.csv");
        fs::write(&path, "old\n").unwrap();
        let err = atomic_write_with(&path, "output file", |w| {
            w.write_all(b"half a file")?;
            bail!("the writer failed")
        })
        .unwrap_err();
        assert!(format!("{err:#}").contains("the writer failed"), "{err:#}");
        assert_eq!(fs::read_to_string(&path).unwrap(), "old\n");
        let left: Vec<_> = fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(left, vec![std::ffi::OsString::from("out.csv")]);
        // More than the buffer's 1 MiB, so the writer flushes on the way.
        let big = "x".repeat(3 << 20);
        atomic_write_with(&path, "output file", |w| {
            w.write_all(big.as_bytes())?;
            Ok(())
        })
        .unwrap();
        assert_eq!(fs::read_to_string(&path).unwrap(), big);
    }
}
