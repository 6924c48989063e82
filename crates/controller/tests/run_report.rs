//! `report.html` end to end on the `shaketable` binary: a simulation with telemetry writes a
//! self-contained report holding the text report's tracking numbers and every figure as
//! inline data; `report run DIR` regenerates it byte for byte; a bad directory is refused by
//! name; a live vibration test's report embeds every PNG its report wrote and its pass/fail
//! table, whose figures are those of the test's own summary.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

mod cli;
use cli::{bin, repo, sine_profile as profile};

fn dir(name: &str) -> PathBuf {
    cli::fresh_dir("report", name)
}

fn shaketable(args: &[&str]) -> Output {
    Command::new(bin())
        .args(args)
        .current_dir(repo())
        .output()
        .unwrap()
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// Standard base64 decoding (RFC 4648 §4), written here independently of the encoder under
/// test; `None` on any character outside the alphabet or a bad length.
fn unbase64(t: &str) -> Option<Vec<u8>> {
    let val = |c: u8| -> Option<u32> {
        Some(match c {
            b'A'..=b'Z' => c - b'A',
            b'a'..=b'z' => c - b'a' + 26,
            b'0'..=b'9' => c - b'0' + 52,
            b'+' => 62,
            b'/' => 63,
            _ => return None,
        } as u32)
    };
    let b = t.as_bytes();
    if !b.len().is_multiple_of(4) {
        return None;
    }
    let mut out = Vec::new();
    for q in b.chunks(4) {
        let pad = q.iter().rev().take_while(|&&c| c == b'=').count();
        let mut n = 0u32;
        for &c in &q[..4 - pad] {
            n = (n << 6) | val(c)?;
        }
        n <<= 6 * pad as u32;
        let bytes = [(n >> 16) as u8, (n >> 8) as u8, n as u8];
        out.extend_from_slice(&bytes[..3 - pad]);
    }
    Some(out)
}

/// Every `<img … src="…">` source of `html`.
fn image_sources(html: &str) -> Vec<&str> {
    html.match_indices("<img ")
        .map(|(i, _)| {
            let tag = &html[i..i + html[i..].find('>').unwrap()];
            let a = tag.find("src=\"").unwrap() + 5;
            &tag[a..a + tag[a..].find('"').unwrap()]
        })
        .collect()
}

/// Nothing in `html` reaches outside the file: no URL with a scheme or a protocol-relative
/// one, no script, no stylesheet link; every image is an inline PNG that decodes.
fn assert_self_contained(html: &str) -> usize {
    for bad in [
        "http://", "https://", "src=\"//", "href=", "<script", "<link", "url(", "@import",
    ] {
        assert!(!html.contains(bad), "report.html contains {bad:?}");
    }
    let srcs = image_sources(html);
    for src in &srcs {
        let data = src
            .strip_prefix("data:image/png;base64,")
            .unwrap_or_else(|| panic!("an image is not inline PNG data: {}", &src[..40]));
        let png = unbase64(data).expect("the image's base64 decodes");
        assert!(png.starts_with(b"\x89PNG\r\n\x1a\n"), "not a PNG");
    }
    srcs.len()
}

/// Per DOF: name and `[rms, peak, rms ref, ratio]` as the text report prints them.
type DofLines = Vec<(String, [String; 4])>;
/// Per actuator: `(name, rms, peak)` as printed.
type ActuatorLines = Vec<(String, String, String)>;

/// The text report's tracking lines.
fn text_tracking(text: &str) -> (DofLines, ActuatorLines) {
    let mut dof = Vec::new();
    let mut act = Vec::new();
    let mut lines = text.lines();
    while let Some(l) = lines.next() {
        if l.starts_with("per DOF (running state): RMS error") {
            for _ in 0..6 {
                let w: Vec<&str> = lines.next().unwrap().split_whitespace().collect();
                // x 1.234 mm 2.345 mm 3.456 mm 0.123
                dof.push((
                    w[0].to_string(),
                    [w[1].into(), w[3].into(), w[5].into(), w[7].into()],
                ));
            }
        }
        if l.starts_with("per actuator: RMS / peak length error") {
            let w: Vec<&str> = lines.next().unwrap().split_whitespace().collect();
            for c in w.chunks(3) {
                let (r, p) = c[1].split_once('/').unwrap();
                act.push((c[0].to_string(), r.to_string(), p.to_string()));
            }
        }
    }
    (dof, act)
}

#[test]
fn a_simulation_with_telemetry_writes_a_self_contained_report_with_the_text_reports_numbers() {
    let d = dir("sim");
    let t = d.join("telemetry");
    let p = profile(&d, 2.0);
    let out = shaketable(&["simulate", "--profile", s(&p), "--telemetry", s(&t)]);
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(
        out.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let html = std::fs::read_to_string(t.join("report.html")).unwrap();
    // The loop-timing figure (the real-clock compute histogram of a simulated clock).
    assert_eq!(assert_self_contained(&html), 1, "one figure: loop timing");
    assert!(html.contains("id=\"timing-figure\""));

    let (dof, act) = text_tracking(&text);
    assert_eq!((dof.len(), act.len()), (6, 6), "{text}");
    for (name, v) in &dof {
        let row = format!(
            "<tr><td>{name}</td><td class=\"num\">{}</td><td class=\"num\">{}</td><td class=\"num\">{}</td><td class=\"num\">{}</td>",
            v[0], v[1], v[2], v[3]
        );
        assert!(html.contains(&row), "{row} not in the report");
    }
    for (name, r, p) in &act {
        let row =
            format!("<tr><td>{name}</td><td class=\"num\">{r}</td><td class=\"num\">{p}</td></tr>");
        assert!(html.contains(&row), "{row} not in the report");
    }
    // Configuration hashes are the telemetry sidecar's; states, cause and pre-check are in.
    let side: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(t.join("simulate.json")).unwrap()).unwrap();
    for k in ["table_sha256", "deployment_sha256", "profile_sha256"] {
        let h = side[k].as_str().unwrap();
        assert!(html.contains(h), "{k} {h} not in the report");
    }
    for needle in [
        "States visited: unconfigured → commissioning → inactive",
        "Final state: <b>finalized</b>",
        "[profile_end]",
        "Pre-check</h2>\n<p>passed: ",
        "shaketable ",
    ] {
        assert!(html.contains(needle), "{needle:?} not in the report");
    }
    assert!(text.contains(&format!("report: {}", t.join("report.html").display())));

    // Regenerated from the directory: the same bytes, to --out and in place.
    let again = d.join("again.html");
    let r = shaketable(&["report", "run", s(&t), "--out", s(&again)]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    assert_eq!(
        std::fs::read(&again).unwrap(),
        std::fs::read(t.join("report.html")).unwrap(),
        "report run wrote a different report"
    );
    let first = std::fs::read(t.join("report.html")).unwrap();
    std::fs::remove_file(t.join("report.html")).unwrap();
    let r = shaketable(&["report", "run", s(&t)]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    assert_eq!(std::fs::read(t.join("report.html")).unwrap(), first);
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn report_run_names_the_directory_and_the_missing_or_corrupt_file() {
    let d = dir("bad");
    let fails = |args: &[&str], want: &[&str]| {
        let r = shaketable(args);
        let err = String::from_utf8_lossy(&r.stderr).into_owned();
        assert_eq!(r.status.code(), Some(1), "{err}");
        for w in want {
            assert!(err.contains(w), "{w:?} not in: {err}");
        }
    };
    let missing = d.join("nowhere");
    fails(
        &["report", "run", s(&missing)],
        &[s(&missing), "not a directory"],
    );
    fails(&["report", "run"], &["report run DIR"]);
    fails(
        &["report", "run", s(&d)],
        &[s(&d), "report.json", "No such file"],
    );
    std::fs::write(d.join("report.json"), "{\"schema\": 1, \"software\": ").unwrap();
    fails(&["report", "run", s(&d)], &[s(&d), "report.json", "EOF"]);

    // A report.json next to the telemetry of another run: the sidecar's hashes differ.
    let t = d.join("t");
    let p = profile(&d, 2.5);
    let out = shaketable(&["simulate", "--profile", s(&p), "--telemetry", s(&t)]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let side = t.join("simulate.json");
    let text = std::fs::read_to_string(&side).unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    let h = v["profile_sha256"].as_str().unwrap().to_string();
    std::fs::write(&side, text.replace(&h, &"0".repeat(64))).unwrap();
    fails(
        &["report", "run", s(&t)],
        &[
            s(&t),
            "simulate.json",
            "profile_sha256",
            "not of the same run",
        ],
    );
    std::fs::remove_file(t.join("simulate.npy")).unwrap();
    fails(
        &["report", "run", s(&t)],
        &["simulate.json", "simulate.npy are missing"],
    );
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn a_vibration_tests_report_embeds_every_png_and_its_pass_fail_table() {
    let d = dir("test");
    let spec = repo().join("tests/browser/ci-random.toml");
    let (t, o) = (d.join("telemetry"), d.join("out"));
    let out = shaketable(&[
        "simulate",
        "--test",
        s(&spec),
        "--out",
        s(&o),
        "--telemetry",
        s(&t),
    ]);
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(
        out.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let td = o.join("ci-random");
    let html = std::fs::read_to_string(td.join("report.html")).unwrap();
    assert_eq!(
        html,
        std::fs::read_to_string(t.join("report.html")).unwrap(),
        "the telemetry directory and the test's directory hold the same report"
    );
    let n = assert_self_contained(&html);
    let mut pngs: Vec<PathBuf> = std::fs::read_dir(&td)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "png"))
        .collect();
    pngs.sort();
    assert!(pngs.len() >= 2, "{pngs:?}");
    assert_eq!(
        n,
        pngs.len() + 1,
        "every PNG of the test and the timing figure"
    );
    let srcs = image_sources(&html);
    for p in &pngs {
        let bytes = std::fs::read(p).unwrap();
        assert!(
            srcs.iter()
                .any(|s| unbase64(&s[22..]).as_deref() == Some(&bytes[..])),
            "{} is not embedded byte for byte",
            p.display()
        );
    }
    // The pass/fail table: one row per driven DOF and criterion and the end, each as the
    // test's own summary prints its figure.
    let rows: Vec<serde_json::Value> =
        serde_json::from_str(&std::fs::read_to_string(td.join("verdict.json")).unwrap()).unwrap();
    assert_eq!(rows.len(), 6 * 2 + 1, "{rows:?}");
    let table = &html[html.find("<table id=\"verdict\">").unwrap()..];
    let table = &table[..table.find("</table>").unwrap()];
    assert_eq!(
        table.matches("<tr class=\"pass\">").count() + table.matches("<tr class=\"fail\">").count(),
        rows.len()
    );
    for r in &rows {
        let (dof, measured, pass) = (
            r["dof"].as_str().unwrap(),
            r["measured"].as_str().unwrap(),
            r["pass"].as_bool().unwrap(),
        );
        let row = format!(
            "<tr class=\"{}\"><td>{}</td><td>{dof}</td><td class=\"num\">{measured}</td>",
            if pass { "pass" } else { "fail" },
            r["criterion"].as_str().unwrap().replace('&', "&amp;")
        );
        assert!(table.contains(&row), "{row} not in the table");
        if r["criterion"]
            .as_str()
            .unwrap()
            .starts_with("largest PSD line deviation")
        {
            // The summary's row for this DOF prints the same deviation.
            let line = text
                .lines()
                .find(|l| l.starts_with(&format!("| {dof} |")) && l.contains(" dB |"))
                .unwrap_or_else(|| panic!("no summary row for {dof}"));
            assert!(
                line.contains(&format!("| {measured} |")),
                "{measured} vs {line}"
            );
            let db: f64 = measured.trim_end_matches(" dB").parse().unwrap();
            assert_eq!(pass, db <= 3.0, "{r}");
        }
    }
    assert!(html.contains("ran to its end"));
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn report_test_writes_a_report_per_test_with_the_verdict_of_its_own_summary() {
    let d = dir("offline");
    let short = "[identification]\nframe = 512\naverages = 16\n[levels]\nsteps = [[-6.0, 2.0], [0.0, 12.0]]\n";
    let sine = format!("schema_version = 1\nname = \"s\"\ntype = \"sine\"\n{short}[sine]\nf_start = 10.0\nf_end = 20.0\noctaves_per_minute = 6.0\n[[sine.reference]]\ndof = \"x\"\namplitude_g = 0.1\n");
    let record = repo().join("configs/profiles/records/synthetic-6dof.csv");
    let twr = format!("schema_version = 1\nname = \"w\"\ntype = \"replication\"\n[identification]\nframe = 512\naverages = 16\n[replication]\nfile = \"{}\"\nband = [2.0, 30.0]\niterations = 2\n", s(&record));
    let (sp, wp) = (d.join("s.toml"), d.join("w.toml"));
    std::fs::write(&sp, sine).unwrap();
    std::fs::write(&wp, twr).unwrap();
    let out = d.join("out");
    let r = shaketable(&[
        "report",
        "test",
        "--spec",
        s(&sp),
        "--spec",
        s(&wp),
        "--payload",
        "rated",
        "--out",
        s(&out),
        "--doc",
        s(&d.join("doc.md")),
    ]);
    let md = String::from_utf8(r.stdout).unwrap();
    assert!(
        r.status.success(),
        "{md}{}",
        String::from_utf8_lossy(&r.stderr)
    );
    for name in ["s", "w"] {
        let td = out.join(name);
        let html = std::fs::read_to_string(td.join("report.html")).unwrap();
        let n = assert_self_contained(&html);
        let pngs = std::fs::read_dir(&td)
            .unwrap()
            .filter(|e| {
                e.as_ref()
                    .unwrap()
                    .path()
                    .extension()
                    .is_some_and(|x| x == "png")
            })
            .count();
        assert!(pngs >= 2);
        assert_eq!(
            n, pngs,
            "{name}: every PNG, and no loop figure (no loop ran)"
        );
        assert!(!html.contains("id=\"lifecycle\"") && !html.contains("id=\"timing\""));
        let rows: Vec<serde_json::Value> =
            serde_json::from_str(&std::fs::read_to_string(td.join("verdict.json")).unwrap())
                .unwrap();
        assert_eq!(
            html.matches("<tr class=\"pass\">").count()
                + html.matches("<tr class=\"fail\">").count(),
            rows.len()
        );
        for v in &rows {
            let (crit, dof, measured) = (
                v["criterion"].as_str().unwrap(),
                v["dof"].as_str().unwrap(),
                v["measured"].as_str().unwrap(),
            );
            assert!(html.contains(&format!("<td>{dof}</td><td class=\"num\">{measured}</td>")));
            if dof == "test" {
                continue;
            }
            // The figure is the one the summary prints in its DOF row.
            let line = md
                .lines()
                .find(|l| {
                    l.starts_with(&format!("| {dof} | ")) && l.contains(&format!("| {measured} |"))
                })
                .unwrap_or_else(|| panic!("{crit} {dof} {measured} not in the summary:\n{md}"));
            let pct: f64 = measured.trim_end_matches(" %").parse().unwrap();
            let limit = if name == "s" {
                100.0 * (1.0 - 10f64.powf(-3.0 / 20.0))
            } else {
                10.0
            };
            assert_eq!(v["pass"].as_bool().unwrap(), pct <= limit + 0.05, "{line}");
        }
        if name == "s" {
            assert_eq!(rows.len(), 2, "x and the end: {rows:?}");
        } else {
            assert!(rows.len() >= 3, "{rows:?}");
        }
    }
    let _ = std::fs::remove_dir_all(&d);
}
