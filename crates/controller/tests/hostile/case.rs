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
    /// A valid value the table may not be able to play (a random or sine reference level):
    /// exits 0, or is refused by the drive pre-check with every listed text in stderr (the
    /// file, the level step, the largest permissible level).
    AcceptedOrBeyondTable(Vec<String>),
}
