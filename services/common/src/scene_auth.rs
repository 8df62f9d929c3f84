//! Scenes only from the registry (SEC-6): the registry signs every `Scene` it publishes or
//! answers with a key it shares with the corrector (HMAC-SHA256 over the message encoded with
//! an empty `signature`); a corrector given the key refuses any scene without a valid
//! signature, whoever managed to put it on `scene/*` or answer `registry/*/snapshot`.
//!
//! Why a signature and not only the router's access control: the access control exists only
//! behind a router with authentication; in peer mode (the local default) anyone on the network
//! segment can publish. `ikq-orchestrator run` makes a fresh key per run, compose a key per
//! deployment (`deploy/zenoh/make_secrets.py`).

use std::path::Path;

use anyhow::{Context, Result, bail};
use ikq_proto::{Message, Scene};
use ring::hmac;

/// Bytes of key material in a key file (hex-encoded there).
pub const KEY_BYTES: usize = 32;

/// The registry's and the corrector's shared scene key.
#[derive(Clone)]
pub struct SceneKey(hmac::Key);

impl std::fmt::Debug for SceneKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("SceneKey(..)")
    }
}

fn unhex(text: &str) -> Option<Vec<u8>> {
    let t = text.trim();
    if !t.len().is_multiple_of(2) {
        return None;
    }
    (0..t.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(t.get(i..i + 2)?, 16).ok())
        .collect()
}

impl SceneKey {
    pub fn from_bytes(bytes: &[u8]) -> Self {
        Self(hmac::Key::new(hmac::HMAC_SHA256, bytes))
    }

    /// Read a key file: 64 hex digits (what [`SceneKey::write_new`] writes).
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("cannot read the scene key {}", path.display()))?;
        let Some(bytes) = unhex(&text).filter(|b| b.len() == KEY_BYTES) else {
            bail!(
                "scene key {}: expected {} hex digits",
                path.display(),
                2 * KEY_BYTES
            );
        };
        Ok(Self::from_bytes(&bytes))
    }

    /// Write a fresh random key to `path` (created with mode 0600) and return it.
    pub fn write_new(path: &Path) -> Result<Self> {
        use std::io::Write;
        let mut bytes = [0u8; KEY_BYTES];
        ring::rand::SecureRandom::fill(&ring::rand::SystemRandom::new(), &mut bytes)
            .map_err(|_| anyhow::anyhow!("no random source for the scene key"))?;
        let hex: String = bytes.iter().map(|b| format!("{b:02x}")).collect();
        let mut options = std::fs::OpenOptions::new();
        options.write(true).create_new(true);
        #[cfg(unix)]
        std::os::unix::fs::OpenOptionsExt::mode(&mut options, 0o600);
        let mut f = options
            .open(path)
            .with_context(|| format!("cannot create the scene key {}", path.display()))?;
        f.write_all(format!("{hex}\n").as_bytes())?;
        Ok(Self::from_bytes(&bytes))
    }

    /// The key that seals the registry's state file: derived from this one (so a signature
    /// over a scene is never a valid record, nor the other way round).
    pub fn state_seal(&self) -> crate::sealed::Seal {
        crate::sealed::Seal::keyed(hmac::sign(&self.0, b"ikq registry state file").as_ref())
    }

    fn tag(&self, scene: &Scene) -> hmac::Tag {
        let mut unsigned = scene.clone();
        unsigned.signature.clear();
        hmac::sign(&self.0, &unsigned.encode_to_vec())
    }

    /// Set `scene.signature`.
    pub fn sign(&self, scene: &mut Scene) {
        scene.signature = self.tag(scene).as_ref().to_vec();
    }

    /// Does `scene` carry this key's signature (constant-time comparison)?
    pub fn verify(&self, scene: &Scene) -> bool {
        let mut unsigned = scene.clone();
        unsigned.signature.clear();
        hmac::verify(&self.0, &unsigned.encode_to_vec(), &scene.signature).is_ok()
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn only_the_key_holder_can_sign_and_any_change_breaks_the_signature() {
        let key = SceneKey::from_bytes(&[7; KEY_BYTES]);
        let mut scene = Scene {
            world: "w".into(),
            version: 5,
            ..Default::default()
        };
        assert!(!key.verify(&scene), "unsigned");
        key.sign(&mut scene);
        assert!(key.verify(&scene));
        let other = SceneKey::from_bytes(&[8; KEY_BYTES]);
        assert!(!other.verify(&scene));
        let mut forged = scene.clone();
        forged.version = 6;
        assert!(
            !key.verify(&forged),
            "a replayed signature on another version"
        );
        forged = scene.clone();
        forged.world = "x".into();
        assert!(!key.verify(&forged), "on another world");
    }

    #[test]
    fn key_files_round_trip_and_bad_ones_are_refused() {
        let dir = std::env::temp_dir().join(format!("ikq-scene-key-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("scene.key");
        let written = SceneKey::write_new(&path).unwrap();
        let mut scene = Scene::default();
        written.sign(&mut scene);
        assert!(SceneKey::load(&path).unwrap().verify(&scene));
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            let mode = std::fs::metadata(&path).unwrap().permissions().mode();
            assert_eq!(mode & 0o777, 0o600);
        }
        assert!(SceneKey::write_new(&path).is_err(), "never overwritten");
        std::fs::write(&path, "abc").unwrap();
        assert!(SceneKey::load(&path).is_err());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
