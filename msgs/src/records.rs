//! The processes' trace files: whole records only, and a write that fails
//! (a full disk) says which file, leaves the records before it readable,
//! and ends the process with its own exit code.

use std::fs::File;
use std::io::{self, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

/// Exit code of an agent or target-sim that could not write its files in
/// the run directory (docs/protocol.md, "Exit codes").
pub const EXIT_CANNOT_WRITE: u8 = 5;

/// A record could not be written.
#[derive(Debug, thiserror::Error)]
#[error("writing {}: {source}", path.display())]
pub struct WriteError {
    pub path: PathBuf,
    #[source]
    pub source: io::Error,
}

/// A trace file written a whole JSON line at a time.
#[derive(Debug)]
pub struct RecordFile {
    file: File,
    path: PathBuf,
    /// Bytes of whole records so far.
    len: u64,
}

impl RecordFile {
    /// `file`, opened at `path` for writing or appending, holding whole
    /// records only.
    pub fn new(file: File, path: &Path) -> io::Result<RecordFile> {
        let len = file.metadata()?.len();
        Ok(RecordFile {
            file,
            path: path.to_path_buf(),
            len,
        })
    }

    /// Append `line` and its newline in one write. If the write fails, what
    /// part of it reached the file is cut off, so the file ends with its
    /// last whole record.
    pub fn append(&mut self, line: &str) -> Result<(), WriteError> {
        let mut buf = String::with_capacity(line.len() + 1);
        buf.push_str(line);
        buf.push('\n');
        match self.file.write_all(buf.as_bytes()) {
            Ok(()) => {
                self.len += buf.len() as u64;
                Ok(())
            }
            Err(source) => {
                // Best effort: a file that cannot be cut (a device) has
                // nothing of the record in it anyway.
                let _ = self.file.set_len(self.len);
                let _ = self.file.seek(SeekFrom::Start(self.len));
                Err(WriteError {
                    path: self.path.clone(),
                    source,
                })
            }
        }
    }
}

/// Make a write past the file-size limit (`ulimit -f`, as batch systems
/// set it) an error, EFBIG, that [`RecordFile::append`] reports, instead
/// of SIGXFSZ killing the process.
pub fn file_size_limit_is_an_error() {
    // SAFETY: setting a signal's disposition to SIG_IGN, before any
    // thread of ours could be interrupted by it.
    unsafe {
        libc::signal(libc::SIGXFSZ, libc::SIG_IGN);
    }
}

/// Whether `e` is, or was caused by, a failed record write (an
/// `anyhow::Error` passes as `e.as_ref()`).
pub fn is_write_error(e: &(dyn std::error::Error + 'static)) -> bool {
    std::iter::successors(Some(e), |e| e.source()).any(|c| c.is::<WriteError>())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_failed_write_names_the_file_and_leaves_whole_records() {
        let dir = std::env::temp_dir().join(format!("colro-records-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("t.jsonl");
        let mut r = RecordFile::new(File::create(&p).unwrap(), &p).unwrap();
        r.append("{\"k\":0}").unwrap();
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "{\"k\":0}\n");
        // /dev/full takes nothing: every write fails with ENOSPC.
        let full = Path::new("/dev/full");
        let dev = std::fs::OpenOptions::new().write(true).open(full).unwrap();
        let mut r = RecordFile::new(dev, full).unwrap();
        let e = r.append("{\"k\":0}").unwrap_err();
        // ENOSPC is 28 (Linux, asm-generic/errno-base.h).
        assert_eq!(e.source.raw_os_error(), Some(28));
        assert!(e.to_string().starts_with("writing /dev/full: "), "{e}");
        // Wrapped in a context, as the processes' errors are.
        #[derive(Debug, thiserror::Error)]
        #[error("step 3")]
        struct Step(#[source] WriteError);
        assert!(is_write_error(&Step(e)));
        assert!(!is_write_error(&std::io::Error::other("x")));
        let _ = std::fs::remove_dir_all(&dir);
    }
}
