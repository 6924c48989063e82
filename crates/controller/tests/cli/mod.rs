//! What the tests that run the `shaketable` binary or its simulation share: the binary's
//! path, the repository, a fresh directory per test and the default sine of a given length.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

/// The `shaketable` binary cargo built for these tests.
pub fn bin() -> &'static str {
    env!("CARGO_BIN_EXE_shaketable")
}

/// The repository's root (configs/, docs/).
pub fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// A fresh, empty directory per call (tests run in parallel, and a rerun starts clean):
/// `<tmp>/st-<suite>-<pid>-<name>-<n>`.
pub fn fresh_dir(suite: &str, name: &str) -> PathBuf {
    static N: AtomicUsize = AtomicUsize::new(0);
    let d = std::env::temp_dir().join(format!(
        "st-{suite}-{}-{name}-{}",
        std::process::id(),
        N.fetch_add(1, Ordering::Relaxed)
    ));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The default 6-DOF sine (configs/profiles/sine6.toml), `seconds` long, written in `d`.
pub fn sine_profile(d: &Path, seconds: f64) -> PathBuf {
    let text = std::fs::read_to_string(repo().join("configs/profiles/sine6.toml")).unwrap();
    assert!(text.contains("duration = 10.0"));
    let p = d.join("sine.toml");
    std::fs::write(
        &p,
        text.replace("duration = 10.0", &format!("duration = {seconds}")),
    )
    .unwrap();
    p
}
