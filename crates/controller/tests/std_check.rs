//! `shaketable check --config` on standard-profile deployments: the default one passes and
//! prints its classic-CAN load table and PDO maps; each configuration error is refused with
//! the file, the field, the node, the object and the value (a bad EDS path, an unmappable
//! object, a type mismatch, a bus over its load limit, `[[calibration.actuator]]` present,
//! the estimator left on the platform sensor).

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::atomic::{AtomicUsize, Ordering};

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn default_text() -> String {
    std::fs::read_to_string(repo().join("configs/deployment-cia408.toml")).unwrap()
}

/// `check --config` on `text`, written beside a copy of configs/eds; (success, stdout+stderr).
fn check(text: &str) -> (bool, String) {
    static N: AtomicUsize = AtomicUsize::new(0);
    let d = std::env::temp_dir().join(format!(
        "std_check_{}_{}",
        std::process::id(),
        N.fetch_add(1, Ordering::SeqCst)
    ));
    std::fs::create_dir_all(d.join("eds")).unwrap();
    for f in ["valve-408.eds", "position-406.eds", "io-401.eds"] {
        std::fs::copy(repo().join("configs/eds").join(f), d.join("eds").join(f)).unwrap();
    }
    let p = d.join("deployment.toml");
    std::fs::write(&p, text).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_shaketable"))
        .args(["check", "--config"])
        .arg(&p)
        .output()
        .unwrap();
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    let _ = std::fs::remove_dir_all(&d);
    (out.status.success(), text)
}

#[test]
fn default_standard_deployment_passes_and_prints_its_load() {
    let out = Command::new(env!("CARGO_BIN_EXE_shaketable"))
        .args(["check", "--config"])
        .arg(repo().join("configs/deployment-cia408.toml"))
        .output()
        .unwrap();
    let s = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{s}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(s.contains("classic") && s.contains("76.4%"), "{s}");
    assert!(
        s.contains("RPDO1 0x201 4 B: 0x6040:00 u16, 0x6300:01 i16"),
        "{s}"
    );
    assert!(s.contains(": ok (1000 Hz, 4 buses"), "{s}");
}

#[test]
fn bad_eds_path() {
    let (ok, s) = check(&default_text().replacen("eds/position-406.eds", "eds/nope.eds", 1));
    assert!(!ok);
    assert!(
        s.contains("deployment.toml") && s.contains("can.node[1].eds"),
        "{s}"
    );
    assert!(s.contains("S1.pos") && s.contains("nope.eds"), "{s}");
}

#[test]
fn unmappable_object() {
    // 0x6314:01 (hold set-point) is not mappable.
    let (ok, s) = check(&default_text().replacen(
        "spool = { object = 0x6300, sub = 1,",
        "spool = { object = 0x6314, sub = 1,",
        1,
    ));
    assert!(!ok);
    assert!(
        s.contains("can.actuator[0].spool.object") && s.contains("0x6314:01"),
        "{s}"
    );
    assert!(s.contains("S1.valve") && s.contains("RPDO"), "{s}");
}

#[test]
fn type_mismatch() {
    let (ok, s) = check(&default_text().replacen(
        "pressure_a = { node = \"IO1\", object = 0x6401, sub = 1, type = \"i16\"",
        "pressure_a = { node = \"IO1\", object = 0x6401, sub = 1, type = \"u32\"",
        1,
    ));
    assert!(!ok);
    assert!(
        s.contains("can.actuator[0].pressure_a.type") && s.contains("IO1"),
        "{s}"
    );
    assert!(s.contains("0x6401:01") && s.contains("INTEGER16"), "{s}");
}

#[test]
fn bus_over_its_load_limit() {
    let (ok, s) =
        check(&default_text().replacen("load_limit_percent = 80", "load_limit_percent = 60", 1));
    assert!(!ok);
    assert!(
        s.contains("can.bus[0]") && s.contains("exceeds the limit 60 %"),
        "{s}"
    );
}

#[test]
fn calibration_and_platform_sensor_refused() {
    let with_cal = default_text().replacen(
        "[controller.estimator]",
        "[[calibration.actuator]]\nname = \"S1\"\nzero = 2.0\n\n[controller.estimator]",
        1,
    );
    let (ok, s) = check(&with_cal);
    assert!(!ok);
    assert!(
        s.contains("calibration.actuator") && s.contains("scale"),
        "{s}"
    );
    let (ok, s) = check(&default_text().replacen(
        "use_platform_sensor = false",
        "use_platform_sensor = true",
        1,
    ));
    assert!(!ok);
    assert!(
        s.contains("controller.estimator.use_platform_sensor"),
        "{s}"
    );
}
