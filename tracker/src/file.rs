//! Reading the files a user names: regular files only (a device, FIFO or folder would hang the
//! read, feed it without end, or fail with an unclear error), and a text file no larger than
//! what such a file can sensibly hold, said in the error.
use std::io::Read;
use std::path::Path;

/// Scenarios, overlays, topics and extrinsic files: a few kB each.
pub const TEXT_LIMIT: u64 = 4 << 20;
/// Recorded paths (CSV): an hour of 200 Hz rows is about 20 MB.
pub const CSV_LIMIT: u64 = 256 << 20;

fn mib(bytes: u64) -> String {
    format!("{} MiB", bytes >> 20)
}

/// That `path` is a regular file (after links), in words of `what` (e.g. "the scenario").
pub fn check_regular(path: &Path, what: &str) -> Result<u64, String> {
    let m = std::fs::metadata(path).map_err(|e| match e.kind() {
        std::io::ErrorKind::NotFound => format!("{what} was not found"),
        _ => format!("cannot read {what} ({e})"),
    })?;
    if m.is_dir() {
        return Err(format!("{what} is a folder, not a file"));
    }
    if !m.is_file() {
        return Err(format!("{what} is not a regular file (a device, FIFO or socket)"));
    }
    Ok(m.len())
}

/// Reads at most `limit` bytes of a regular file; a larger one is an error.
pub fn read_bounded(path: &Path, what: &str, limit: u64) -> Result<Vec<u8>, String> {
    check_regular(path, what)?;
    let f = std::fs::File::open(path).map_err(|e| format!("cannot read {what} ({e})"))?;
    let mut bytes = Vec::new();
    f.take(limit + 1).read_to_end(&mut bytes).map_err(|e| format!("cannot read {what} ({e})"))?;
    if bytes.len() as u64 > limit {
        return Err(format!("{what} is larger than {}, the most tandem reads of it", mib(limit)));
    }
    Ok(bytes)
}

/// As `read_bounded`, as UTF-8 text.
pub fn read_text(path: &Path, what: &str, limit: u64) -> Result<String, String> {
    String::from_utf8(read_bounded(path, what, limit)?)
        .map_err(|e| format!("{what} is not UTF-8 text (byte {})", e.utf8_error().valid_up_to()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_bounded_regular_files_are_read() {
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join("a.toml");
        std::fs::write(&f, "x = 1").unwrap();
        assert_eq!(read_text(&f, "the file", 16).unwrap(), "x = 1");
        assert!(read_text(&f, "the file", 4).unwrap_err().contains("larger than"));
        assert!(read_text(dir.path(), "the file", 16).unwrap_err().contains("folder"));
        let e = read_text(Path::new("/dev/zero"), "the file", TEXT_LIMIT).unwrap_err();
        assert!(e.contains("not a regular file"), "{e}");
        assert!(
            read_text(&dir.path().join("b"), "the file", 16).unwrap_err().contains("not found")
        );
        std::fs::write(&f, [0xff, 0xfe]).unwrap();
        assert!(read_text(&f, "the file", 16).unwrap_err().contains("UTF-8"));
    }
}
