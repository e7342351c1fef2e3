//! Atomic output files, for every program of the workspace: written to a temporary file
//! beside the target, flushed to disk, then renamed over it, so that an interrupted run
//! never leaves a truncated blob, CSV or trace behind (at worst a `.bas-tmp-*` file).

use std::io::{self, Write};
use std::path::Path;

/// Writes to `path` atomically through `f`, which gets a buffered writer. The file gets
/// the usual `rw-r--r--` permissions, not the temporary file's private ones.
pub fn write_with(path: &Path, f: impl FnOnce(&mut dyn Write) -> io::Result<()>) -> io::Result<()> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    let tmp = tempfile::Builder::new()
        .prefix(".bas-tmp-")
        .tempfile_in(dir)?;
    {
        let mut w = io::BufWriter::new(tmp.as_file());
        f(&mut w)?;
        w.flush()?;
    }
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        tmp.as_file()
            .set_permissions(std::fs::Permissions::from_mode(0o644))?;
    }
    tmp.as_file().sync_all()?;
    tmp.persist(path).map_err(|e| e.error)?;
    Ok(())
}

/// Writes `bytes` to `path` atomically.
pub fn write(path: &Path, bytes: &[u8]) -> io::Result<()> {
    write_with(path, |w| w.write_all(bytes))
}

#[cfg(test)]
mod test {
    use super::*;
    use std::time::{Duration, Instant};

    /// Where `a_killed_write_leaves_no_file` tells its child process to write.
    const KILL_DIR: &str = "BAS_CLI_ATOMIC_KILL_DIR";

    /// The child side of `a_killed_write_leaves_no_file`: writes half a file, says so, and
    /// waits inside the write to be killed. Does nothing when run on its own.
    #[test]
    #[ignore = "a child process of a_killed_write_leaves_no_file"]
    fn killed_writer() {
        let Some(dir) = std::env::var_os(KILL_DIR) else {
            return;
        };
        let dir = std::path::PathBuf::from(dir);
        let _ = write_with(&dir.join("out.csv"), |w| {
            w.write_all(b"half")?;
            w.flush()?;
            std::fs::write(dir.join("ready"), b"")?;
            loop {
                std::thread::sleep(Duration::from_secs(1));
            }
        });
    }

    /// A process killed in the middle of a write (the exact moment, not a guess by timing)
    /// leaves the half-written temporary file and no output file.
    #[test]
    fn a_killed_write_leaves_no_file() {
        let dir = tempfile::tempdir().unwrap();
        let mut child = std::process::Command::new(std::env::current_exe().unwrap())
            .args(["--exact", "atomic::test::killed_writer", "--ignored"])
            .env(KILL_DIR, dir.path())
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .unwrap();
        let started = Instant::now();
        while !dir.path().join("ready").exists() {
            assert!(
                started.elapsed() < Duration::from_secs(120),
                "the writer never started"
            );
            if let Some(status) = child.try_wait().unwrap() {
                panic!("the writer ended before its kill: {status}");
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        child.kill().unwrap();
        child.wait().unwrap();
        let mut names: Vec<String> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name().into_string().unwrap())
            .collect();
        names.sort();
        assert_eq!(names.len(), 2, "{names:?}");
        assert!(names[0].starts_with(".bas-tmp-"), "{names:?}");
        assert_eq!(names[1], "ready");
        assert_eq!(std::fs::read(dir.path().join(&names[0])).unwrap(), b"half");
    }

    #[test]
    fn a_failed_write_leaves_the_old_file() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("out.bin");
        write(&p, b"first").unwrap();
        let r = write_with(&p, |w| {
            w.write_all(b"half")?;
            Err(io::Error::other("interrupted"))
        });
        assert!(r.is_err());
        assert_eq!(std::fs::read(&p).unwrap(), b"first");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            let mode = std::fs::metadata(&p).unwrap().permissions().mode();
            assert_eq!(mode & 0o777, 0o644);
        }
    }
}
