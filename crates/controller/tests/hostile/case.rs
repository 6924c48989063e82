//! The case type shared by every generator of the hostile-input test.

/// One malformed (or deliberately valid) input given to the real `shaketable` binary.
pub struct Case {
    /// Unique, e.g. "deployment/safety.stale_cycles=4294967295".
    pub name: String,
    /// Arguments to the `shaketable` binary; the text "{dir}" is replaced by the case's temp dir.
    pub args: Vec<String>,
    /// Files written into the temp dir first: (file name, contents).
    pub files: Vec<(String, String)>,
    pub expect: Expect,
}

pub enum Expect {
    /// Exits non-zero with a clear error; every listed text must appear in stderr (e.g. the field name, the value).
    Refused(Vec<String>),
    /// Exits 0.
    Accepted,
    /// A valid value the hardware may not take with the rest of the file: a random or sine
    /// reference level the table cannot play, or a period the bus cannot carry. Exits 0, or is
    /// refused by the check that knows (the drive pre-check: the file, the level step, the
    /// largest permissible level; the bus-load check: the bus, its load and the most it fits)
    /// with every listed text in stderr.
    AcceptedOrBeyondHardware(Vec<String>),
}
