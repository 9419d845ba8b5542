//! Ownership of an output folder by one way of making it. In: the folder, the name of
//! its stamp file, and a fingerprint of everything the folder's contents depend on
//! (inputs, robot, configuration). Out: the stamp written on first use, or one error
//! line when the folder was filled another way — so a rerun resumes its own work and
//! never mixes it with outputs made with other settings.

use std::path::Path;

/// A SHA-256 digest built from labelled parts; the hex string is what a stamp file holds.
#[derive(Clone, Default)]
pub struct Fingerprint(sha2::Sha256);

impl Fingerprint {
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds one part; parts are separated, so ("ab", "c") and ("a", "bc") differ.
    pub fn part(mut self, bytes: impl AsRef<[u8]>) -> Self {
        use sha2::Digest;
        let b = bytes.as_ref();
        self.0.update((b.len() as u64).to_le_bytes());
        self.0.update(b);
        self
    }

    /// Adds a value as its JSON text.
    pub fn json<T: serde::Serialize>(self, value: &T) -> Self {
        let bytes = serde_json::to_vec(value).unwrap_or_default();
        self.part(bytes)
    }

    /// Adds a file's bytes, or a marker when it does not exist.
    pub fn file(self, path: &Path) -> std::io::Result<Self> {
        match std::fs::read(path) {
            Ok(b) => Ok(self.part(b"file").part(b)),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(self.part(b"no file")),
            Err(e) => Err(std::io::Error::new(e.kind(), format!("{}: {e}", path.display()))),
        }
    }

    pub fn hex(self) -> String {
        use sha2::Digest;
        self.0.finalize().iter().map(|b| format!("{b:02x}")).collect()
    }
}

/// Records `fingerprint` in `dir/stamp`, or refuses a folder whose stamp holds another:
/// the error names the folder and says `made_otherwise` (what differs, e.g. "its clips
/// were curated with another robot, configuration or input") and `remedy`.
pub fn claim_folder(dir: &Path, stamp: &str, fingerprint: &str, made_otherwise: &str, remedy: &str) -> std::io::Result<()> {
    let p = dir.join(stamp);
    match std::fs::read_to_string(&p) {
        Ok(old) if old.trim() == fingerprint => Ok(()),
        Ok(old) => {
            let old = old.trim();
            Err(std::io::Error::other(format!(
                "{}: {made_otherwise} (fingerprint {} here, {} now); {remedy}",
                dir.display(),
                &old[..old.len().min(12)],
                &fingerprint[..fingerprint.len().min(12)]
            )))
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => crate::write_atomic(&p, format!("{fingerprint}\n").as_bytes()),
        Err(e) => Err(std::io::Error::new(e.kind(), format!("{}: {e}", p.display()))),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parts_are_separated_and_order_matters() {
        let a = Fingerprint::new().part("ab").part("c").hex();
        assert_ne!(a, Fingerprint::new().part("a").part("bc").hex());
        assert_ne!(a, Fingerprint::new().part("c").part("ab").hex());
        assert_eq!(a, Fingerprint::new().part("ab").part("c").hex());
        assert_eq!(a.len(), 64);
    }

    #[test]
    fn a_folder_is_claimed_once_and_refused_to_another_fingerprint() {
        let dir = tempfile::tempdir().unwrap();
        let f1 = Fingerprint::new().part("one").hex();
        let f2 = Fingerprint::new().part("two").hex();
        claim_folder(dir.path(), "x.fingerprint", &f1, "made otherwise", "use another").unwrap();
        claim_folder(dir.path(), "x.fingerprint", &f1, "made otherwise", "use another").unwrap();
        let e = claim_folder(dir.path(), "x.fingerprint", &f2, "made otherwise", "use another").unwrap_err().to_string();
        assert!(e.contains("made otherwise") && e.contains(&f1[..12]) && e.contains(&f2[..12]) && e.lines().count() == 1, "{e}");
        assert_eq!(std::fs::read_to_string(dir.path().join("x.fingerprint")).unwrap().trim(), f1);
    }
}
