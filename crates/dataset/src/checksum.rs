//! sha256 checksums, hex-encoded, as `build.json` and the FGD extractor
//! record their inputs and shards.

use std::io::{Read, Write};
use std::path::Path;

use sha2::{Digest, Sha256};

/// sha256 of a file, hex.
pub fn file_sha256(path: &Path) -> std::io::Result<String> {
    let mut file = std::fs::File::open(path)?;
    let mut hasher = Sha256::new();
    let mut buffer = vec![0u8; 1 << 20];
    loop {
        let n = file.read(&mut buffer)?;
        if n == 0 {
            break;
        }
        hasher.update(&buffer[..n]);
    }
    Ok(hex(&hasher.finalize()))
}

/// Lower-case hex of `bytes`.
pub fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// A writer that hashes what passes through it.
pub struct HashingWriter<W> {
    inner: W,
    hasher: Sha256,
}

impl<W: Write> HashingWriter<W> {
    pub fn new(inner: W) -> HashingWriter<W> {
        HashingWriter {
            inner,
            hasher: Sha256::new(),
        }
    }

    /// The writer, and the sha256 (hex) of everything written to it.
    pub fn finish(self) -> (W, String) {
        (self.inner, hex(&self.hasher.finalize()))
    }
}

impl<W: Write> Write for HashingWriter<W> {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let n = self.inner.write(buf)?;
        self.hasher.update(&buf[..n]);
        Ok(n)
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.inner.flush()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_hashing_writer_gives_the_file_checksum() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("f");
        let mut out = HashingWriter::new(std::fs::File::create(&path).unwrap());
        for k in 0..300u32 {
            out.write_all(&k.to_le_bytes().repeat(k as usize)).unwrap();
        }
        let (_, sha) = out.finish();
        assert_eq!(sha, file_sha256(&path).unwrap());
        // sha256("abc"), FIPS 180-2 appendix B.1.
        let (_, abc) = {
            let mut w = HashingWriter::new(Vec::new());
            w.write_all(b"abc").unwrap();
            w.finish()
        };
        assert_eq!(
            abc,
            "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
        );
    }
}
