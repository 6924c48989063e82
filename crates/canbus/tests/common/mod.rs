//! Shared by the config and in-memory bus tests.

/// The shipped deployment.
pub const DEFAULT: &str = include_str!("../../../../configs/deployment.toml");

/// The shipped deployment without any `specimen_channels` line: tests that cut the sensor/I/O
/// node's block out, or set their own count, start from it (the shipped file may fit some).
pub fn without_specimen_channels() -> String {
    DEFAULT
        .lines()
        .filter(|l| !l.trim_start().starts_with("specimen_channels"))
        .flat_map(|l| [l, "\n"])
        .collect()
}
