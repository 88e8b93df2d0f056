//! Bounded reading: only regular files (symlinks to them are followed),
//! checked before and after opening, so a FIFO, a device or a directory is
//! refused instead of blocking or streaming for ever; at most a documented
//! number of bytes is read ([`CONFIG_CAP`], or the caller's cap), and the
//! text must be UTF-8.

use anyhow::{bail, Context, Result};
use std::fs::{self, File, Metadata};
use std::io::Read;
use std::os::unix::fs::FileTypeExt;
use std::path::Path;

/// The largest experiment file read: 16 MiB (a dense N x N weight of
/// N = 1000 in TOML is about 10 MB).
pub const CONFIG_CAP: u64 = 16 << 20;

/// What a path is, in words, for errors.
pub fn kind(meta: &Metadata) -> &'static str {
    let t = meta.file_type();
    if t.is_symlink() {
        "a symbolic link"
    } else if t.is_dir() {
        "a directory"
    } else if t.is_fifo() {
        "a FIFO"
    } else if t.is_char_device() || t.is_block_device() {
        "a device"
    } else if t.is_socket() {
        "a socket"
    } else if t.is_file() {
        "a regular file"
    } else {
        "not a regular file"
    }
}

/// Reads `path` as UTF-8 text of at most `cap` bytes; `what` names the file
/// in errors ("trial file", "experiment file", ...).
pub fn read_text(path: &Path, what: &str, cap: u64) -> Result<String> {
    let shown = path.display();
    let meta = fs::metadata(path).with_context(|| format!("cannot read {what} {shown}"))?;
    if !meta.is_file() {
        bail!(
            "{what} {shown} is {}, not a regular file; give a regular file",
            kind(&meta)
        );
    }
    if meta.len() > cap {
        bail!(
            "{what} {shown} has {} bytes, over the cap of {cap} bytes for this file",
            meta.len()
        );
    }
    let file = File::open(path).with_context(|| format!("cannot read {what} {shown}"))?;
    // The path may have been swapped between the check and the open.
    let meta = file
        .metadata()
        .with_context(|| format!("cannot read {what} {shown}"))?;
    if !meta.is_file() {
        bail!(
            "{what} {shown} is {}, not a regular file; give a regular file",
            kind(&meta)
        );
    }
    let mut bytes = Vec::with_capacity(meta.len().min(cap) as usize);
    file.take(cap + 1)
        .read_to_end(&mut bytes)
        .with_context(|| format!("cannot read {what} {shown}"))?;
    if bytes.len() as u64 > cap {
        bail!("{what} {shown} is over the cap of {cap} bytes for this file (it grew while read)");
    }
    String::from_utf8(bytes).map_err(|e| {
        anyhow::anyhow!(
            "{what} {shown} is not UTF-8 text (invalid byte at offset {})",
            e.utf8_error().valid_up_to()
        )
    })
}

/// The folder a file path lives in (`.` for a bare name).
pub fn parent_of(path: &Path) -> &Path {
    path.parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."))
}
