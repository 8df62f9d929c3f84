//! Append-only files of sealed records (SEC-25): the orchestrator's run journal and the
//! registry's state file. One owner for how a record is framed, checked and dropped.
//!
//! A file starts with a header (`MAGIC`, then whether its records are keyed) and holds records
//!
//! ```text
//! len: u32 LE | head: 8 bytes | payload: len bytes | tag: 32 bytes
//! ```
//!
//! `head` is the first 8 bytes of an HMAC-SHA256 over the record's index and `len`, `tag` one
//! over the index, `len` and the payload. With a key (the registry's scene key) nobody without
//! it can write a record that reads back; without one the same construction with a public key
//! is a checksum (it finds a flipped bit, a moved or a deleted record, not a forger).
//!
//! On open: only a torn last record is dropped (fewer bytes than a length and its head, or a
//! record whose head checks but whose end is past the end of the file: a crash in the middle
//! of the last append, never acknowledged). Anything else that does not check refuses the
//! open, naming the file and the byte offset. A length beyond the file's bound is refused
//! before anything is read into memory for it, and only a regular file is read (a symlink, a
//! device or a pipe is refused).

use std::fs::{File, OpenOptions};
use std::io::{Read, Write};
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use ring::hmac;

/// The first bytes of every sealed file.
pub const MAGIC: &[u8; 8] = b"IKQSEAL1";
/// The header: `MAGIC`, one byte saying whether the records are keyed (1) or checksummed (0),
/// seven zero bytes.
const HEADER_BYTES: usize = 16;
/// The bytes before a record's payload: its length and its head.
const PREFIX_BYTES: usize = 4 + 8;
/// The bytes after it: its tag.
const TAG_BYTES: usize = 32;
/// The public key of checksummed files.
const CHECKSUM_KEY: &[u8] = b"ikq sealed file checksum, no secret";

/// How a file's records are sealed.
#[derive(Clone)]
pub struct Seal {
    key: hmac::Key,
    keyed: bool,
}

impl std::fmt::Debug for Seal {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Seal {{ keyed: {} }}", self.keyed)
    }
}

impl Seal {
    /// Records only the holder of `secret` can write.
    pub fn keyed(secret: &[u8]) -> Self {
        Self {
            key: hmac::Key::new(hmac::HMAC_SHA256, secret),
            keyed: true,
        }
    }

    /// Records anyone can write but nobody can change by accident.
    pub fn checksum() -> Self {
        Self {
            key: hmac::Key::new(hmac::HMAC_SHA256, CHECKSUM_KEY),
            keyed: false,
        }
    }

    fn header(&self) -> [u8; HEADER_BYTES] {
        let mut h = [0u8; HEADER_BYTES];
        h[..MAGIC.len()].copy_from_slice(MAGIC);
        h[MAGIC.len()] = u8::from(self.keyed);
        h
    }

    fn head(&self, index: u64, len: u32) -> [u8; 8] {
        let mut ctx = hmac::Context::with_key(&self.key);
        ctx.update(b"head");
        ctx.update(&index.to_le_bytes());
        ctx.update(&len.to_le_bytes());
        let tag = ctx.sign();
        let mut out = [0u8; 8];
        out.copy_from_slice(&tag.as_ref()[..8]);
        out
    }

    fn tag(&self, index: u64, payload: &[u8]) -> hmac::Tag {
        hmac::sign(&self.key, &signed(index, payload))
    }

    /// One framed record.
    fn frame(&self, index: u64, payload: &[u8]) -> Vec<u8> {
        let len = payload.len() as u32;
        let mut out = Vec::with_capacity(PREFIX_BYTES + payload.len() + TAG_BYTES);
        out.extend_from_slice(&len.to_le_bytes());
        out.extend_from_slice(&self.head(index, len));
        out.extend_from_slice(payload);
        out.extend_from_slice(self.tag(index, payload).as_ref());
        out
    }
}

/// What a file holds: its records' payloads and the length of its checked part.
#[derive(Debug)]
struct Replay {
    payloads: Vec<Vec<u8>>,
    complete: usize,
}

/// Check `bytes` (a whole file) record by record.
fn replay(bytes: &[u8], seal: &Seal, max_record_bytes: usize, path: &Path) -> Result<Replay> {
    let corrupt = |at: usize, what: String| {
        anyhow::anyhow!("corrupt file {} at byte {at}: {what}", path.display())
    };
    let header = seal.header();
    if bytes.len() < HEADER_BYTES {
        // A crash while the file was made: only a prefix of the header is not a refusal.
        if header.starts_with(bytes) {
            return Ok(Replay {
                payloads: Vec::new(),
                complete: 0,
            });
        }
        return Err(corrupt(0, "not a sealed ikq file (a bad header)".into()));
    }
    if bytes[..MAGIC.len()] != MAGIC[..] {
        return Err(corrupt(0, "not a sealed ikq file (no magic)".into()));
    }
    if bytes[..HEADER_BYTES] != header {
        let theirs = if bytes[MAGIC.len()] == 1 {
            "keyed"
        } else {
            "checksummed"
        };
        let ours = if seal.keyed { "a key" } else { "no key" };
        return Err(corrupt(
            0,
            format!("its records are {theirs}, and it was opened with {ours}"),
        ));
    }
    let mut payloads = Vec::new();
    let mut at = HEADER_BYTES;
    while at < bytes.len() {
        let rest = &bytes[at..];
        let index = payloads.len() as u64;
        if rest.len() < PREFIX_BYTES {
            break; // torn within the length or the head
        }
        let len = u32::from_le_bytes([rest[0], rest[1], rest[2], rest[3]]);
        if rest[4..PREFIX_BYTES] != seal.head(index, len) {
            return Err(corrupt(
                at,
                format!("record {index}: its length does not check"),
            ));
        }
        if len as usize > max_record_bytes {
            return Err(corrupt(
                at,
                format!("record {index}: {len} bytes, more than the {max_record_bytes} allowed"),
            ));
        }
        let end = PREFIX_BYTES + len as usize + TAG_BYTES;
        let Some(record) = rest.get(..end) else {
            break; // torn: the head checks, the rest never made it
        };
        let payload = &record[PREFIX_BYTES..PREFIX_BYTES + len as usize];
        let tag = &record[PREFIX_BYTES + len as usize..];
        if hmac::verify(&seal.key, &signed(index, payload), tag).is_err() {
            return Err(corrupt(
                at,
                format!("record {index}: its contents do not check"),
            ));
        }
        payloads.push(payload.to_vec());
        at += end;
    }
    Ok(Replay {
        payloads,
        complete: at,
    })
}

/// The bytes a record's tag covers.
fn signed(index: u64, payload: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(6 + 8 + 4 + payload.len());
    out.extend_from_slice(b"record");
    out.extend_from_slice(&index.to_le_bytes());
    out.extend_from_slice(&(payload.len() as u32).to_le_bytes());
    out.extend_from_slice(payload);
    out
}

/// Open `path` for reading only if it is a regular file (not through a symlink).
fn open_regular(path: &Path) -> Result<Option<File>> {
    let meta = match std::fs::symlink_metadata(path) {
        Ok(m) => m,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(e).with_context(|| format!("cannot read {}", path.display())),
    };
    if !meta.file_type().is_file() {
        bail!(
            "{} is not a regular file (a symlink, a device or a pipe is never read)",
            path.display()
        );
    }
    let file = File::open(path).with_context(|| format!("cannot read {}", path.display()))?;
    // What was opened, not what the name pointed at a moment before.
    if !file.metadata()?.file_type().is_file() {
        bail!("{} is not a regular file", path.display());
    }
    Ok(Some(file))
}

/// An append-only file of sealed records.
#[derive(Debug)]
pub struct SealedFile {
    path: PathBuf,
    file: File,
    seal: Seal,
    max_record_bytes: usize,
    records: u64,
    /// The length of the records that checked and were appended.
    bytes: u64,
    /// A failed append could not be cut off again.
    poisoned: bool,
}

impl SealedFile {
    /// Open (or create) `path` and return its records' payloads, in order. A torn last record
    /// is dropped (with a warning) and cut from the file; anything else that does not check is
    /// an error naming the file and the offset.
    pub fn open(path: &Path, seal: Seal, max_record_bytes: usize) -> Result<(Self, Vec<Vec<u8>>)> {
        let (payloads, complete, len) = match open_regular(path)? {
            Some(file) => {
                let len = file.metadata()?.len();
                let mut bytes = Vec::new();
                file.take(len)
                    .read_to_end(&mut bytes)
                    .with_context(|| format!("cannot read {}", path.display()))?;
                let r = replay(&bytes, &seal, max_record_bytes, path)?;
                (r.payloads, r.complete, bytes.len())
            }
            None => (Vec::new(), 0, 0),
        };
        if complete == 0 {
            // New, or a crash left part of the header: start the file over.
            crate::durable::write_atomic(path, &seal.header())?;
        } else if complete < len {
            tracing::warn!(
                path = %path.display(),
                at_byte = complete,
                dropped_bytes = len - complete,
                "dropping a half-written last record"
            );
            let f = OpenOptions::new().write(true).open(path)?;
            f.set_len(complete as u64)?;
            f.sync_all()?;
        }
        let file = OpenOptions::new()
            .append(true)
            .open(path)
            .with_context(|| format!("cannot open {}", path.display()))?;
        let records = payloads.len() as u64;
        let bytes = file.metadata()?.len();
        Ok((
            Self {
                path: path.to_owned(),
                file,
                seal,
                max_record_bytes,
                records,
                bytes,
                poisoned: false,
            },
            payloads,
        ))
    }

    /// Append one record and make it durable. A write that fails (a full disk) is cut off
    /// again, so a later append never follows half a record; if even that fails the file takes
    /// no more appends (what it holds is still read back, its torn end dropped).
    pub fn append(&mut self, payload: &[u8]) -> std::io::Result<()> {
        self.check_size(payload)?;
        if self.poisoned {
            return Err(std::io::Error::other(format!(
                "{}: an earlier append could not be undone; restart to go on",
                self.path.display()
            )));
        }
        let frame = self.seal.frame(self.records, payload);
        let written = self
            .file
            .write_all(&frame)
            .and_then(|()| self.file.sync_data());
        if let Err(e) = written {
            if self
                .file
                .set_len(self.bytes)
                .and_then(|()| self.file.sync_data())
                .is_err()
            {
                self.poisoned = true;
            }
            return Err(e);
        }
        self.bytes += frame.len() as u64;
        self.records += 1;
        Ok(())
    }

    /// Replace the whole file with `payloads`, all or nothing (compaction).
    pub fn rewrite<'a>(
        &mut self,
        payloads: impl IntoIterator<Item = &'a [u8]>,
    ) -> std::io::Result<()> {
        let mut bytes = self.seal.header().to_vec();
        let mut n = 0u64;
        for p in payloads {
            self.check_size(p)?;
            bytes.extend_from_slice(&self.seal.frame(n, p));
            n += 1;
        }
        crate::durable::write_atomic(&self.path, &bytes)?;
        self.file = OpenOptions::new().append(true).open(&self.path)?;
        self.records = n;
        self.bytes = bytes.len() as u64;
        self.poisoned = false;
        Ok(())
    }

    fn check_size(&self, payload: &[u8]) -> std::io::Result<()> {
        if payload.len() > self.max_record_bytes {
            return Err(std::io::Error::other(format!(
                "a record of {} bytes is more than the {} {} allows",
                payload.len(),
                self.max_record_bytes,
                self.path.display()
            )));
        }
        Ok(())
    }

    /// Records in the file.
    pub fn records(&self) -> u64 {
        self.records
    }

    pub fn path(&self) -> &Path {
        &self.path
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    struct Dir(PathBuf);
    impl Dir {
        fn new(name: &str) -> Self {
            let d = std::env::temp_dir().join(format!("ikq-sealed-{name}-{}", std::process::id()));
            let _ = std::fs::remove_dir_all(&d);
            std::fs::create_dir_all(&d).unwrap();
            Self(d)
        }
    }
    impl Drop for Dir {
        fn drop(&mut self) {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }

    const MAX: usize = 1024;

    fn three(path: &Path, seal: &Seal) -> Vec<u8> {
        let _ = std::fs::remove_file(path);
        let (mut f, old) = SealedFile::open(path, seal.clone(), MAX).unwrap();
        assert!(old.is_empty());
        for p in [&b"first"[..], b"second", b"third"] {
            f.append(p).unwrap();
        }
        std::fs::read(path).unwrap()
    }

    fn reopen(path: &Path, seal: &Seal) -> Result<Vec<Vec<u8>>> {
        SealedFile::open(path, seal.clone(), MAX).map(|(_, p)| p)
    }

    fn err(r: Result<Vec<Vec<u8>>>) -> String {
        format!("{:#}", r.unwrap_err())
    }

    #[test]
    fn records_read_back_and_only_a_torn_last_one_is_dropped() {
        let dir = Dir::new("torn");
        let path = dir.0.join("j");
        let seal = Seal::checksum();
        let whole = three(&path, &seal);
        assert_eq!(
            reopen(&path, &seal).unwrap(),
            [&b"first"[..], b"second", b"third"]
        );
        // A crash anywhere inside the last append: the first two stay, the file is cut.
        let third_at = whole.len() - (PREFIX_BYTES + 5 + TAG_BYTES);
        for cut in [third_at + 1, third_at + PREFIX_BYTES, whole.len() - 1] {
            std::fs::write(&path, &whole[..cut]).unwrap();
            assert_eq!(
                reopen(&path, &seal).unwrap(),
                [&b"first"[..], b"second"],
                "cut {cut}"
            );
            assert_eq!(std::fs::read(&path).unwrap().len(), third_at);
        }
        // Appending after the cut continues the numbering.
        let (mut f, _) = SealedFile::open(&path, seal.clone(), MAX).unwrap();
        f.append(b"fourth").unwrap();
        assert_eq!(
            reopen(&path, &seal).unwrap(),
            [&b"first"[..], b"second", b"fourth"]
        );
        // A crash while the file was made.
        std::fs::write(&path, &MAGIC[..3]).unwrap();
        assert!(reopen(&path, &seal).unwrap().is_empty());
    }

    #[test]
    fn every_other_change_refuses_the_open_naming_the_offset() {
        let dir = Dir::new("tamper");
        let path = dir.0.join("j");
        let seal = Seal::checksum();
        let whole = three(&path, &seal);
        let second_at = HEADER_BYTES + PREFIX_BYTES + 5 + TAG_BYTES;
        let at = |n: usize| format!("at byte {n}");
        // Any one flipped bit, anywhere: in a length (bit 7 of its first byte), a head, a
        // payload, a tag, the header.
        for (byte, bit, offset) in [
            (second_at, 7, second_at),
            (second_at + 3, 0, second_at),
            (second_at + 5, 2, second_at),
            (second_at + PREFIX_BYTES + 2, 4, second_at),
            (whole.len() - 1, 0, second_at + PREFIX_BYTES + 6 + TAG_BYTES),
            (2, 1, 0),
            (MAGIC.len(), 0, 0),
        ] {
            let mut bad = whole.clone();
            bad[byte] ^= 1 << bit;
            std::fs::write(&path, &bad).unwrap();
            let e = err(reopen(&path, &seal));
            assert!(e.contains(&at(offset)), "byte {byte} bit {bit}: {e}");
            assert!(e.contains(&path.display().to_string()), "{e}");
            assert_eq!(
                std::fs::read(&path).unwrap(),
                bad,
                "a refused file is left as found"
            );
        }
        // A record deleted from the middle, two swapped, one repeated.
        let first = &whole[HEADER_BYTES..second_at];
        let second_end = second_at + PREFIX_BYTES + 6 + TAG_BYTES;
        let second = &whole[second_at..second_end];
        for bad in [
            [&whole[..HEADER_BYTES], second, &whole[second_end..]].concat(),
            [&whole[..HEADER_BYTES], second, first, &whole[second_end..]].concat(),
            [&whole[..second_end], second].concat(),
        ] {
            std::fs::write(&path, &bad).unwrap();
            assert!(err(reopen(&path, &seal)).contains("does not check"));
        }
        // Trailing zeros longer than a record's prefix are no torn record.
        std::fs::write(&path, [&whole[..], &[0u8; 16]].concat()).unwrap();
        assert!(err(reopen(&path, &seal)).contains(&at(whole.len())));
        // Records written with a key do not read without it, nor with another.
        let keyed = Seal::keyed(&[7; 32]);
        let whole = three(&path, &keyed);
        assert_eq!(reopen(&path, &keyed).unwrap().len(), 3);
        assert!(err(reopen(&path, &seal)).contains("keyed"));
        assert!(err(reopen(&path, &Seal::keyed(&[8; 32]))).contains("does not check"));
        // ... and a record re-sealed as a checksum does not pass as keyed.
        let forged = [&keyed.header()[..], &seal.frame(0, b"moved")].concat();
        std::fs::write(&path, &forged).unwrap();
        assert!(err(reopen(&path, &keyed)).contains("does not check"));
        drop(whole);
    }

    #[test]
    fn sizes_are_bounded_and_only_regular_files_are_read() {
        let dir = Dir::new("bounds");
        let path = dir.0.join("j");
        let seal = Seal::checksum();
        let (mut f, _) = SealedFile::open(&path, seal.clone(), 8).unwrap();
        assert!(
            f.append(&[0u8; 9]).is_err(),
            "a record past the bound is never written"
        );
        f.append(&[0u8; 8]).unwrap();
        assert!(
            err(SealedFile::open(&path, seal.clone(), 4).map(|(_, p)| p))
                .contains("more than the 4")
        );
        #[cfg(unix)]
        {
            let link = dir.0.join("link");
            std::os::unix::fs::symlink("/dev/zero", &link).unwrap();
            assert!(err(reopen(&link, &seal)).contains("not a regular file"));
            std::os::unix::fs::symlink(&path, dir.0.join("to-file")).unwrap();
            assert!(err(reopen(&dir.0.join("to-file"), &seal)).contains("not a regular file"));
        }
        assert!(err(reopen(&dir.0, &seal)).contains("not a regular file"));
        // Compaction: the file holds exactly what was rewritten, and goes on from there.
        let (mut f, _) = SealedFile::open(&path, seal.clone(), MAX).unwrap();
        f.rewrite([&b"a"[..], b"b"]).unwrap();
        f.append(b"c").unwrap();
        assert_eq!(f.records(), 3);
        assert_eq!(reopen(&path, &seal).unwrap(), [&b"a"[..], b"b", b"c"]);
    }
}
