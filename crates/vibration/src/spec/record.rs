//! The record loader of replication tests: a CSV acceleration history, checked row by row
//! (errors name the record and the line) and resampled to the loop rate.

use super::error::{RecordError, RecordProblem};
use shaketable_motion::profile::signal::G;
use std::path::{Path, PathBuf};

/// Longest record, s: a replication plays it in every iteration (docs/vibration.md,
/// "Sizes").
pub(crate) const MAX_RECORD_S: f64 = 3600.0;
/// Most rows of a record, and most samples of the record resampled to the loop rate.
pub(crate) const MAX_RECORD_SAMPLES: usize = 1 << 23;

/// All six DOFs, in order: the columns of a 6-DOF record.
pub const ALL_DOFS: [usize; 6] = [0, 1, 2, 3, 4, 5];

/// A recorded 6-DOF acceleration history resampled to `fs` (linear interpolation; the
/// replication band-limits it afterwards). Columns: time, then x y z (unit `translation`)
/// and roll pitch yaw (rad/s²). `#` lines are comments; the first other line is a header.
pub fn load_record(
    path: &Path,
    translation_in_g: bool,
    fs: f64,
) -> Result<Vec<[f64; 6]>, RecordError> {
    load_record_columns(path, translation_in_g, fs, &ALL_DOFS)
}

/// [`load_record`] of a record whose columns after time are the DOFs `dofs` (indices
/// x = 0 … yaw = 5, e.g. `[0, 1]` for a two-component earthquake record); the DOFs it
/// does not carry are zero (held at rest by the replication, reported as "n/a").
pub fn load_record_columns(
    path: &Path,
    translation_in_g: bool,
    fs: f64,
    dofs: &[usize],
) -> Result<Vec<[f64; 6]>, RecordError> {
    let text = std::fs::read_to_string(path).map_err(|e| RecordError {
        file: path.to_path_buf(),
        line: None,
        problem: RecordProblem::Unreadable {
            kind: e.kind(),
            message: e.to_string(),
        },
    })?;
    parse_record_columns(
        &text,
        &path.display().to_string(),
        translation_in_g,
        fs,
        dofs,
    )
}

/// [`load_record`] on text; `name` names it in errors.
#[cfg(test)]
pub(super) fn parse_record(
    text: &str,
    name: &str,
    translation_in_g: bool,
    fs: f64,
) -> Result<Vec<[f64; 6]>, RecordError> {
    parse_record_columns(text, name, translation_in_g, fs, &ALL_DOFS)
}

/// [`load_record_columns`] on text.
pub(super) fn parse_record_columns(
    text: &str,
    name: &str,
    translation_in_g: bool,
    fs: f64,
    dofs: &[usize],
) -> Result<Vec<[f64; 6]>, RecordError> {
    let expected = 1 + dofs.len();
    let err = |line: Option<usize>, problem: RecordProblem| RecordError {
        file: PathBuf::from(name),
        line,
        problem,
    };
    let mut t = Vec::new();
    let mut v: Vec<[f64; 6]> = Vec::new();
    let mut header = false;
    let mut last_line = 0;
    for (i, line) in text.lines().enumerate() {
        let l = line.trim();
        if l.is_empty() || l.starts_with('#') {
            continue;
        }
        if !header {
            header = true;
            if l.split(',')
                .next()
                .is_some_and(|c| c.trim().parse::<f64>().is_err())
            {
                continue;
            }
        }
        if t.len() >= MAX_RECORD_SAMPLES {
            return Err(err(
                Some(i + 1),
                RecordProblem::TooManyRows {
                    max: MAX_RECORD_SAMPLES,
                },
            ));
        }
        let cols: Vec<&str> = l.split(',').map(str::trim).collect();
        if cols.len() != expected {
            return Err(err(
                Some(i + 1),
                RecordProblem::Columns {
                    found: cols.len(),
                    expected,
                },
            ));
        }
        let mut row = [0.0; 7];
        for (j, (c, r)) in cols.iter().zip(row.iter_mut()).enumerate() {
            *r = c
                .parse::<f64>()
                .ok()
                .filter(|x| x.is_finite())
                .ok_or_else(|| {
                    err(
                        Some(i + 1),
                        RecordProblem::NotFinite {
                            column: j + 1,
                            text: (*c).to_string(),
                        },
                    )
                })?;
        }
        if let Some(&last) = t.last() {
            if row[0] <= last {
                return Err(err(
                    Some(i + 1),
                    RecordProblem::TimeNotIncreasing { time: row[0] },
                ));
            }
        }
        last_line = i + 1;
        t.push(row[0]);
        let k = if translation_in_g { G } else { 1.0 };
        let mut dof = [0.0; 6];
        for (j, &d) in dofs.iter().enumerate() {
            if let (Some(o), Some(&x)) = (dof.get_mut(d), row.get(j + 1)) {
                *o = if d < 3 { x * k } else { x };
            }
        }
        v.push(dof);
    }
    if t.len() < 2 {
        return Err(err(None, RecordProblem::TooShort));
    }
    let (t0, t1) = (t[0], t[t.len() - 1]);
    // Bounded at the last row, whose time sets the length, before it is resampled.
    if !(t1 - t0 <= MAX_RECORD_S && (t1 - t0) * fs <= MAX_RECORD_SAMPLES as f64) {
        return Err(err(
            Some(last_line),
            RecordProblem::TooLong {
                time: t1,
                first: t0,
                max_s: MAX_RECORD_S.min(MAX_RECORD_SAMPLES as f64 / fs),
            },
        ));
    }
    let m = ((t1 - t0) * fs).floor() as usize + 1;
    let mut out = Vec::with_capacity(m);
    let mut j = 0;
    for i in 0..m {
        let ti = t0 + i as f64 / fs;
        while j + 2 < t.len() && t[j + 1] < ti {
            j += 1;
        }
        let (ta, tb) = (t[j], t[j + 1]);
        let a = ((ti - ta) / (tb - ta)).clamp(0.0, 1.0);
        out.push(core::array::from_fn(|d| {
            v[j][d] + a * (v[j + 1][d] - v[j][d])
        }));
    }
    Ok(out)
}
