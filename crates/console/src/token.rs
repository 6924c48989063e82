//! The operator token: 256 random bits from the OS (`getrandom`), hex, written to a file
//! that is mode 0600 from its creation (a temporary file created with `O_CREAT|O_EXCL` and
//! mode 0600 in the same directory, then renamed over the path), and compared in constant
//! time.

use std::io::Write;
use std::os::unix::fs::OpenOptionsExt;
use std::path::{Path, PathBuf};

/// The token's length, bytes of randomness (hex doubles it).
pub const TOKEN_BYTES: usize = 32;

/// The operator token.
#[derive(Clone)]
pub struct Token {
    hex: String,
}

impl std::fmt::Debug for Token {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        // Never in a log.
        f.write_str("Token(…)")
    }
}

impl Token {
    /// A fresh token from the OS's random source.
    pub fn generate() -> std::io::Result<Token> {
        let mut b = [0u8; TOKEN_BYTES];
        getrandom::fill(&mut b).map_err(|e| std::io::Error::other(e.to_string()))?;
        Ok(Token::from_bytes(&b))
    }

    fn from_bytes(b: &[u8]) -> Token {
        let mut hex = String::with_capacity(b.len() * 2);
        for x in b {
            hex.push_str(&format!("{x:02x}"));
        }
        Token { hex }
    }

    /// The token's text (64 hex digits).
    pub fn as_str(&self) -> &str {
        &self.hex
    }

    /// True when `presented` is the token; the time taken does not depend on where the two
    /// first differ (every byte is compared).
    pub fn matches(&self, presented: &[u8]) -> bool {
        let want = self.hex.as_bytes();
        if presented.len() != want.len() {
            return false;
        }
        let mut diff = 0u8;
        for (a, b) in want.iter().zip(presented) {
            diff |= a ^ b;
        }
        diff == 0
    }

    /// Writes the token to `path`, mode 0600 from the start: a temporary file beside it
    /// created exclusively with mode 0600, written, synced and renamed over `path` (a file
    /// left there by an earlier run is replaced, never reopened with its old mode).
    pub fn write_to(&self, path: &Path) -> std::io::Result<()> {
        let dir = match path.parent() {
            Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
            _ => PathBuf::from("."),
        };
        let name = path.file_name().map_or_else(
            || "console.token".into(),
            |n| n.to_string_lossy().into_owned(),
        );
        let tmp = dir.join(format!(".{name}.{}.tmp", std::process::id()));
        // One left by a killed process with this pid goes first.
        let _ = std::fs::remove_file(&tmp);
        let result = (|| {
            let mut f = std::fs::OpenOptions::new()
                .write(true)
                .create_new(true)
                .mode(0o600)
                .open(&tmp)?;
            f.write_all(self.hex.as_bytes())?;
            f.write_all(b"\n")?;
            f.sync_all()?;
            std::fs::rename(&tmp, path)
        })();
        if result.is_err() {
            let _ = std::fs::remove_file(&tmp);
        }
        result
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_token_is_64_hex_digits_and_matches_only_itself() {
        let t = Token::generate().unwrap();
        let u = Token::generate().unwrap();
        assert_eq!(t.as_str().len(), 64);
        assert!(t.as_str().bytes().all(|c| c.is_ascii_hexdigit()));
        assert_ne!(t.as_str(), u.as_str());
        assert!(t.matches(t.as_str().as_bytes()));
        assert!(!t.matches(u.as_str().as_bytes()));
        assert!(!t.matches(&t.as_str().as_bytes()[..63]));
        assert!(!t.matches(b""));
        let mut flipped = t.as_str().as_bytes().to_vec();
        flipped[63] ^= 1;
        assert!(!t.matches(&flipped));
        assert_eq!(format!("{t:?}"), "Token(…)");
    }
}
