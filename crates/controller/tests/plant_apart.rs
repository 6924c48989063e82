//! `shaketable simulate --plant-table` / `--plant-payload`: the simulated table set apart
//! from the controller's model. A heavier plant payload or a plant with 0.8× valve gain
//! changes what the plant does (load pressures, tracking error) while the controller's
//! reference and model stay the nominal ones; a plant equal to the model gives the same
//! records as no switch at all; a plant table of other joint geometry, a payload file
//! without `[controller.payload]` and a payload out of range are refused by name. The
//! records are read by this test's own `.npy` reader, not the writer's code.

use std::path::{Path, PathBuf};
use std::process::Command;

use shaketable_controller::simulate::{simulate, SimOptions};

mod cli;
use cli::repo as root;

fn dir(name: &str) -> PathBuf {
    cli::fresh_dir("pa", name)
}

fn reference_table() -> String {
    std::fs::read_to_string(root().join("configs/reference-table.toml")).unwrap()
}

/// Columns of a telemetry `.npy` (every column 8 bytes a value), parsed from its header:
/// (name, first value's index in the record, values).
struct Npy {
    cols: Vec<(String, usize, usize)>,
    width: usize,
    words: Vec<[u8; 8]>,
}

impl Npy {
    fn read(p: &Path) -> Npy {
        let b = std::fs::read(p).unwrap();
        assert_eq!(&b[..8], b"\x93NUMPY\x01\x00", "{}", p.display());
        let hlen = u16::from_le_bytes([b[8], b[9]]) as usize;
        let h = String::from_utf8_lossy(&b[10..10 + hlen]).into_owned();
        let descr = &h[h.find("'descr': [").unwrap()..h.find("], 'fortran_order'").unwrap()];
        let mut cols = Vec::new();
        let mut at = 0;
        for entry in descr.split("('").skip(1) {
            let name = entry[..entry.find('\'').unwrap()].to_string();
            let n = match entry.find(", (") {
                Some(i) => entry[i + 3..]
                    .chars()
                    .take_while(char::is_ascii_digit)
                    .collect::<String>()
                    .parse()
                    .unwrap(),
                None => 1,
            };
            cols.push((name, at, n));
            at += n;
        }
        let words = b[10 + hlen..]
            .chunks_exact(8)
            .map(|c| c.try_into().unwrap())
            .collect();
        Npy {
            cols,
            width: at,
            words,
        }
    }

    fn records(&self) -> usize {
        self.words.len() / self.width
    }

    fn col(&self, name: &str) -> (usize, usize) {
        let c = self.cols.iter().find(|c| c.0 == name).unwrap();
        (c.1, c.2)
    }

    fn f(&self, rec: usize, name: &str, k: usize) -> f64 {
        let (at, n) = self.col(name);
        assert!(k < n);
        f64::from_le_bytes(self.words[rec * self.width + at + k])
    }

    fn u(&self, rec: usize, name: &str) -> u64 {
        let (at, _) = self.col(name);
        u64::from_le_bytes(self.words[rec * self.width + at])
    }

    /// Records in the running state.
    fn running(&self) -> Vec<usize> {
        let code = shaketable_runtime::lifecycle::STATES
            .iter()
            .position(|s| s.name() == "running")
            .unwrap() as u64;
        (0..self.records())
            .filter(|&r| self.u(r, "state") == code)
            .collect()
    }

    /// The set point's bits over the running state (profile time and pose).
    fn reference(&self) -> Vec<[u64; 7]> {
        let run = self.running();
        assert!(run.len() > 5000, "{} running records", run.len());
        run.iter()
            .map(|&r| {
                let mut v = [self.f(r, "profile_t", 0).to_bits(); 7];
                for (k, x) in v[1..].iter_mut().enumerate() {
                    *x = self.f(r, "sp_pose", k).to_bits();
                }
                v
            })
            .collect()
    }

    /// RMS of fk_pose − sp_pose per DOF over the running state (what the report prints).
    fn rms_error(&self) -> [f64; 6] {
        let run = self.running();
        assert!(run.len() > 5000, "{} running records", run.len());
        core::array::from_fn(|d| {
            let s: f64 = run
                .iter()
                .map(|&r| (self.f(r, "fk_pose", d) - self.f(r, "sp_pose", d)).powi(2))
                .sum();
            (s / run.len() as f64).sqrt()
        })
    }

    /// Mean of pa − pb of S1–S3 (the straights carry the weight) over the running state, Pa.
    fn straights_load_pressure(&self) -> f64 {
        let run = self.running();
        let s: f64 = run
            .iter()
            .map(|&r| {
                (0..3)
                    .map(|i| self.f(r, "pa", i) - self.f(r, "pb", i))
                    .sum::<f64>()
            })
            .sum();
        s / (3 * run.len()) as f64
    }

    /// Every word of every column but `except`, record by record.
    fn without(&self, except: &[&str]) -> Vec<[u8; 8]> {
        let skip: Vec<(usize, usize)> = except.iter().map(|n| self.col(n)).collect();
        self.words
            .iter()
            .enumerate()
            .filter(|(i, _)| {
                let k = i % self.width;
                !skip.iter().any(|&(a, n)| k >= a && k < a + n)
            })
            .map(|(_, w)| *w)
            .collect()
    }
}

struct Ran {
    text: String,
    npy: Npy,
    meta: serde_json::Value,
}

/// `simulate` of the embedded sine6 profile with telemetry in `d/name`.
fn run(
    d: &Path,
    name: &str,
    deployment: Option<PathBuf>,
    plant_table: Option<PathBuf>,
    plant_payload: Option<PathBuf>,
) -> Ran {
    let tel = d.join(name);
    let r = simulate(&SimOptions {
        deployment,
        plant_table,
        plant_payload,
        telemetry: Some(tel.clone()),
        ..SimOptions::default()
    })
    .unwrap_or_else(|e| panic!("{name}: {e}"));
    assert_eq!(r.final_state, "finalized", "{name}: {}", r.text);
    assert_eq!(
        r.cause.as_deref(),
        Some("profile_end"),
        "{name}: {}",
        r.text
    );
    let meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(tel.join("simulate.json")).unwrap()).unwrap();
    Ran {
        text: r.text,
        npy: Npy::read(&tel.join("simulate.npy")),
        meta,
    }
}

/// A `[controller.payload]` file of `mass` kg: the rated payload's shape and place.
fn payload_file(d: &Path, name: &str, mass: f64) -> PathBuf {
    let p = d.join(name);
    std::fs::write(
        &p,
        format!(
            "# the simulated table's payload\n[controller.payload]\nmass = {mass:?}\n\
             com = [0.3, 0.0, 0.4]\nsize = [0.8, 0.8, 0.8]\n"
        ),
    )
    .unwrap();
    p
}

/// The embedded default deployment with `[controller.payload]` of `mass` kg appended.
fn deployment_with_payload(d: &Path, mass: f64) -> PathBuf {
    let text = shaketable_runtime::deployment::DEFAULT_DEPLOYMENT;
    assert!(!text.contains("[controller.payload]"));
    let p = d.join("deployment-heavy.toml");
    std::fs::write(
        &p,
        format!(
            "{text}\n[controller.payload]\nmass = {mass:?}\ncom = [0.3, 0.0, 0.4]\n\
             size = [0.8, 0.8, 0.8]\n"
        ),
    )
    .unwrap();
    p
}

/// `x`'s reference over the running state is `a`'s bit for bit, profile time and pose, but
/// its first record (the set point of the cycle the state is entered, where homing left
/// the table: the plant's).
fn same_reference(a: &Npy, x: &Npy, n: &str) {
    let (ra, rx) = (a.reference(), x.reference());
    assert_eq!(ra.len(), rx.len(), "{n}: running records");
    if let Some(i) = (1..ra.len()).find(|&i| ra[i] != rx[i]) {
        let f = |v: &[u64; 7]| v.map(f64::from_bits);
        panic!(
            "{n}: running record {i}: {:?} vs {:?}",
            f(&ra[i]),
            f(&rx[i])
        );
    }
}

fn sha256(p: &Path) -> String {
    shaketable_runtime::telemetry::sha256_hex(&std::fs::read(p).unwrap())
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(f64::MIN_POSITIVE)
}

#[test]
fn a_heavier_plant_payload_changes_the_plant_while_the_controller_keeps_its_model() {
    let d = dir("payload");
    // A: the model's plant (no payload on either). B: 1 t on the plant only. C: 1 t on
    // both (the controller's model told about it, as the old robustness runs were).
    let a = run(&d, "a", None, None, None);
    let heavy = payload_file(&d, "payload.toml", 1000.0);
    let b = run(&d, "b", None, None, Some(heavy.clone()));
    let c = run(
        &d,
        "c",
        Some(deployment_with_payload(&d, 1000.0)),
        None,
        None,
    );
    // The reference over the running state is the profile's, whatever the plant (homing
    // may take a cycle more or less on another plant).
    for (x, n) in [(&b, "b"), (&c, "c")] {
        same_reference(&a.npy, &x.npy, n);
    }
    // The plant carries 1 t more: the straights' mean load pressure rises by at least
    // half of 1 t's weight over three pistons of the largest area the table's cylinders
    // have (a floor: the straights lean, the cranks carry some, the rod side subtracts).
    let hyd = shaketable_dynamics::hydraulics::Hydraulics::reference().unwrap();
    let area = hyd.cylinders[..3]
        .iter()
        .map(|c| c.area_a)
        .fold(0.0, f64::max);
    let floor = 0.5 * 1000.0 * 9.80665 / (3.0 * area);
    let (pa, pb, pc) = (
        a.npy.straights_load_pressure(),
        b.npy.straights_load_pressure(),
        c.npy.straights_load_pressure(),
    );
    assert!(pb - pa > floor, "A {pa} Pa, B {pb} Pa, floor {floor} Pa");
    // B and C move the same plant: their static loads agree within 5 % of the rise.
    assert!((pb - pc).abs() < 0.05 * (pb - pa), "B {pb} Pa, C {pc} Pa");
    // The tracking error: B (the unchanged controller on the heavier plant) is neither
    // A's (the plant did change) nor C's (the controller was not re-tuned to the plant).
    let (ea, eb, ec) = (a.npy.rms_error(), b.npy.rms_error(), c.npy.rms_error());
    let worst = |x: &[f64; 6], y: &[f64; 6]| (0..6).map(|k| rel(x[k], y[k])).fold(0.0, f64::max);
    eprintln!(
        "RMS error A {ea:?}\nB {eb:?}\nC {ec:?}\nS1-S3 mean pa - pb: A {pa:.0}, B {pb:.0}, \
         C {pc:.0} Pa (floor {floor:.0})"
    );
    assert!(worst(&eb, &ea) > 0.10, "B {eb:?} vs A {ea:?}");
    assert!(worst(&eb, &ec) > 0.10, "B {eb:?} vs C {ec:?}");
    // The report and the record say which plant ran.
    let sha = sha256(&heavy);
    assert!(
        b.text.contains(&format!(
            "plant apart from the controller's model: the controller's table, payload {} \
             (1000 kg, sha256 {sha})",
            heavy.display()
        )) && b.text.contains("[controller.payload] (0 kg)"),
        "{}",
        b.text
    );
    assert_eq!(b.meta["plant_payload_sha256"], sha.as_str());
    assert_eq!(b.meta["plant_payload_mass_kg"], 1000.0);
    assert!(a.meta.get("plant_payload_sha256").is_none());
    assert!(!a.text.contains("plant apart"), "{}", a.text);
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn a_plant_table_with_less_valve_gain_changes_the_tracking_and_equal_files_change_nothing() {
    let d = dir("table");
    let a = run(&d, "a", None, None, None);
    // The same table and the deployment's (zero) payload through the switches: the same
    // plant, so the same records bit for bit but the loop's own compute time.
    let same = d.join("same-table.toml");
    std::fs::write(&same, reference_table()).unwrap();
    let zero = d.join("zero-payload.toml");
    std::fs::write(
        &zero,
        "[controller.payload]\nmass = 0.0\ncom = [0.0, 0.0, 0.0]\nsize = [0.0, 0.0, 0.0]\n",
    )
    .unwrap();
    let s = run(&d, "s", None, Some(same.clone()), Some(zero));
    assert_eq!(s.npy.records(), a.npy.records());
    assert!(
        s.npy.without(&["compute"]) == a.npy.without(&["compute"]),
        "an equal plant changed the records"
    );
    // 0.8× the rated flow of every valve (the straights' and the cranks').
    let text = reference_table();
    assert_eq!(text.matches("rated_flow = 2.5e-3\n").count(), 2);
    let slow = d.join("slow-valves.toml");
    std::fs::write(
        &slow,
        text.replace("rated_flow = 2.5e-3\n", "rated_flow = 2.0e-3\n"),
    )
    .unwrap();
    let v = run(&d, "v", None, Some(slow.clone()), None);
    same_reference(&a.npy, &v.npy, "0.8x valves");
    let (ea, ev) = (a.npy.rms_error(), v.npy.rms_error());
    let worst = (0..6).map(|k| rel(ev[k], ea[k])).fold(0.0, f64::max);
    eprintln!("RMS error nominal {ea:?}\n0.8x valves {ev:?}");
    assert!(worst > 0.05, "0.8x valves {ev:?} vs nominal {ea:?}");
    let sha = sha256(&slow);
    assert!(
        v.text.contains(&format!(
            "plant apart from the controller's model: table {} (sha256 {sha}), the \
             deployment's payload (0 kg)",
            slow.display()
        )),
        "{}",
        v.text
    );
    assert_eq!(v.meta["plant_table_sha256"], sha.as_str());
    assert!(v.meta.get("plant_payload_sha256").is_none());
    let _ = std::fs::remove_dir_all(&d);
}

fn shaketable(args: &[&str]) -> (bool, String) {
    let o = Command::new(cli::bin()).args(args).output().unwrap();
    (
        o.status.success(),
        String::from_utf8_lossy(&o.stderr).into_owned() + &String::from_utf8_lossy(&o.stdout),
    )
}

#[test]
fn a_plant_of_other_geometry_or_a_bad_payload_file_is_refused_by_name() {
    let d = dir("refused");
    let text = reference_table();
    // T1's crank pivot 1 mm further out: the controller's kinematics no longer describe it.
    let moved = d.join("moved.toml");
    let t1 = "crank_pivot = [-2.100000, 0.600000, 1.950000]";
    assert_eq!(text.matches(t1).count(), 1);
    std::fs::write(
        &moved,
        text.replace(t1, "crank_pivot = [-2.101000, 0.600000, 1.950000]"),
    )
    .unwrap();
    let line = text.lines().position(|l| l == t1).unwrap() + 1;
    let (ok, out) = shaketable(&["simulate", "--plant-table", moved.to_str().unwrap()]);
    assert!(!ok, "{out}");
    assert!(
        out.contains(&format!(
            "{}: line {line}: bell_crank[0].crank_pivot[0] = -2.101: the plant table's joint \
             geometry must be the controller's table's (the embedded reference table: -2.1) \
             within 0.000000001",
            moved.display()
        )),
        "{out}"
    );
    // A plant table the one table validator refuses is refused as `check` refuses it.
    let bad = d.join("bad.toml");
    std::fs::write(&bad, text.replace("bulk_modulus = ", "bulk_modulus = -")).unwrap();
    let (ok, out) = shaketable(&["simulate", "--plant-table", bad.to_str().unwrap()]);
    let (_, checked) = shaketable(&["check", "--table", bad.to_str().unwrap()]);
    assert!(
        !ok && out.contains("bulk_modulus") && out.contains(&*bad.to_string_lossy()),
        "{out}"
    );
    assert!(checked.contains("bulk_modulus"), "{checked}");
    // A payload file without `[controller.payload]` is not read as no payload.
    let none = d.join("none.toml");
    std::fs::write(&none, "[controller]\nlaw = \"computed_torque\"\n").unwrap();
    let (ok, out) = shaketable(&["simulate", "--plant-payload", none.to_str().unwrap()]);
    assert!(!ok, "{out}");
    assert!(
        out.contains(&format!(
            "{}: --plant-payload: no [controller.payload] section",
            none.display()
        )),
        "{out}"
    );
    // A payload out of range: the deployment's own validator names field, value and range.
    let huge = payload_file(&d, "huge.toml", 1e6);
    let (ok, out) = shaketable(&["simulate", "--plant-payload", huge.to_str().unwrap()]);
    assert!(!ok, "{out}");
    assert!(
        out.contains(&*huge.to_string_lossy())
            && out.contains("controller.payload.mass")
            && out.contains("must be in [0, 5e3], got 1000000"),
        "{out}"
    );
    let _ = std::fs::remove_dir_all(&d);
}
