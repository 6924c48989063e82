//! Sizes from inputs: sample rates, durations, channel starts, sweep rates, shock pulses,
//! time-history CSVs (last time, NaN and infinite cells), replication records, stored FRF
//! headers, test-file lengths and frame counts, `workspace --grid`, and the pre-check
//! (a profile that leaves the workspace under `simulate`, a start off home without a
//! ramp). Each was an allocation abort, a hang or an unclear error before; each must be
//! refused naming the file (or switch), the field and the value, before anything is sized
//! from it.

use crate::case::{Case, Expect};

const PROFILE: &str = "p.toml";
const CHECK_PROFILE: [&str; 3] = ["check", "--profile", "{dir}/p.toml"];
const CHECK_TEST: [&str; 3] = ["check", "--test", "{dir}/t.toml"];

fn case(name: &str, args: &[&str], files: Vec<(&str, String)>, expect: Expect) -> Case {
    Case {
        name: format!("sizes/{name}"),
        args: args.iter().map(|a| a.to_string()).collect(),
        files: files.into_iter().map(|(n, t)| (n.to_string(), t)).collect(),
        expect,
    }
}

fn refused(texts: &[&str]) -> Expect {
    Expect::Refused(texts.iter().map(|t| t.to_string()).collect())
}

/// A 2 s random profile at `sample_rate` (short: an accepted profile is pre-checked).
fn random(sample_rate: &str, duration: &str) -> String {
    format!(
        "sample_rate = {sample_rate}\nduration = {duration}\n[[channel]]\ndof = \"x\"\n\
         type = \"random\"\nseed = 1\npsd = [[5.0, 0.0001], [50.0, 0.0001]]\n"
    )
}

/// A 1 Hz sine on x with `extra` lines in its channel.
fn sine(top: &str, extra: &str) -> String {
    format!(
        "{top}[[channel]]\ndof = \"x\"\ntype = \"sine\"\nfrequency = 1.0\n\
         displacement = 0.01\n{extra}"
    )
}

/// A time history from `rec.csv` on x.
fn time_history() -> String {
    "duration = 2.0\n[[channel]]\ndof = \"x\"\ntype = \"time_history\"\nfile = \"rec.csv\"\n\
     band = [1.0, 20.0]\n"
        .to_string()
}

/// A CSV of `rows` quiet rows at 1 kHz, then `last` as the final row.
fn csv(last: &str) -> String {
    let mut s = String::from("t,a\n");
    for i in 0..200 {
        s.push_str(&format!("{},{}\n", i as f64 * 1e-3, 0.0));
    }
    s.push_str(last);
    s.push('\n');
    s
}

fn profile_cases(out: &mut Vec<Case>) {
    let p = |t: String| vec![(PROFILE, t)];
    // Sample rate: (0, 20000] Hz. 1e9 aborted (allocation of 2e9 samples per record).
    for (v, shown) in [
        ("1e9", "1000000000"),
        ("1e6", "1000000"),
        ("20001.0", "20001"),
        ("1e308", "10000000000000000000000"),
        ("nan", "NaN"),
        ("inf", "inf"),
        ("0.0", "0"),
        ("-1.0", "-1"),
    ] {
        out.push(case(
            &format!("profile/sample_rate={v}"),
            &CHECK_PROFILE,
            p(random(v, "2.0")),
            refused(&[PROFILE, "sample_rate", &format!("= {shown}"), "20000"]),
        ));
    }
    out.push(case(
        "profile/sample_rate=20000",
        &CHECK_PROFILE,
        p(random("20000.0", "2.0")),
        Expect::Accepted,
    ));
    // Duration: (0, 3600] s. 1e7 aborted (random) or ran the pre-check for hours (sine).
    for (v, shown) in [
        ("1e7", "10000000"),
        ("1e6", "1000000"),
        ("3600.5", "3600.5"),
        ("1e308", "10000000000000000000000"),
    ] {
        out.push(case(
            &format!("profile/random.duration={v}"),
            &CHECK_PROFILE,
            p(random("1000.0", v)),
            refused(&[PROFILE, "duration", &format!("= {shown}"), "3600"]),
        ));
        out.push(case(
            &format!("profile/sine.duration={v}"),
            &CHECK_PROFILE,
            p(sine(&format!("duration = {v}\n"), "")),
            refused(&[PROFILE, "duration", &format!("= {shown}"), "3600"]),
        ));
    }
    out.push(case(
        "profile/channel.duration=1e7",
        &CHECK_PROFILE,
        p(sine("", "duration = 1e7\n")),
        refused(&[PROFILE, "channel[0].duration", "= 10000000", "3600"]),
    ));
    // Within the length, past the samples a channel holds: 3000 s at 20 kHz.
    out.push(case(
        "profile/random.samples=3000s*20kHz",
        &CHECK_PROFILE,
        p(random("20000.0", "3000.0")),
        refused(&[
            PROFILE,
            "channel[0].duration",
            "67108864 samples",
            "8388608",
        ]),
    ));
    // A channel's start sets the profile's length.
    for (v, shown) in [
        ("1e12", "1000000000000"),
        ("3601.0", "3601"),
        ("1e308", "1000000000000000000000"),
    ] {
        out.push(case(
            &format!("profile/channel.start={v}"),
            &CHECK_PROFILE,
            p(sine("", &format!("duration = 2.0\nstart = {v}\n"))),
            refused(&[PROFILE, "channel[0].start", &format!("= {shown}"), "3600"]),
        ));
    }
    // A sweep's rate sets its length.
    out.push(case(
        "profile/sweep.octaves_per_minute=1e-9",
        &CHECK_PROFILE,
        p(
            "[[channel]]\ndof = \"x\"\ntype = \"sweep\"\nf_start = 1.0\nf_end = 10.0\n\
           displacement = 0.001\noctaves_per_minute = 1e-9\n"
                .to_string(),
        ),
        refused(&[PROFILE, "channel[0].octaves_per_minute", "= 0.000000001"]),
    ));
    // Shock: pre-pulse, pulse and post-pulse within 3600 s. 1e9 s aborted.
    let shock = |width: &str, comp: &str| {
        format!(
            "[[channel]]\ndof = \"z\"\ntype = \"shock\"\nacceleration_g = 0.2\n\
             pulse_width = {width}\ncompensation = {comp}\n"
        )
    };
    for (w, shown) in [("1e9", "1000000000"), ("1e4", "10000"), ("700.0", "700")] {
        out.push(case(
            &format!("profile/shock.pulse_width={w}"),
            &CHECK_PROFILE,
            p(shock(w, "0.2")),
            refused(&[
                PROFILE,
                "channel[0].pulse_width",
                &format!("= {shown}"),
                "600",
            ]),
        ));
    }
    out.push(case(
        "profile/shock.compensation=1e-300",
        &CHECK_PROFILE,
        p(shock("0.02", "1e-300")),
        refused(&[PROFILE, "channel[0].pulse_width", "= 0.02"]),
    ));
}

fn csv_cases(out: &mut Vec<Case>) {
    let files = |last: &str| vec![(PROFILE, time_history()), ("rec.csv", csv(last))];
    // The last row sets the resampled length: 1e12 aborted. Refused at that row (202).
    for (v, shown) in [
        ("1e12", "1000000000000"),
        ("1e7", "10000000"),
        ("3601", "3601"),
    ] {
        out.push(case(
            &format!("csv/last_time={v}"),
            &CHECK_PROFILE,
            files(&format!("{v},0.0")),
            refused(&["rec.csv:202", "time", &format!("= {shown}"), "3600"]),
        ));
    }
    // NaN and infinite cells parse as floats: they were reported as "at t = 0.00 s the pose
    // leaves the workspace". Refused at their row.
    for (name, row, field) in [
        ("value=NaN", "0.2,NaN", "column 1"),
        ("value=nan", "0.2,nan", "column 1"),
        ("value=inf", "0.2,inf", "column 1"),
        ("value=-inf", "0.2,-inf", "column 1"),
        ("time=NaN", "NaN,0.0", "time"),
        ("time=inf", "inf,0.0", "time"),
    ] {
        out.push(case(
            &format!("csv/{name}"),
            &CHECK_PROFILE,
            files(row),
            refused(&["rec.csv:202", field, row]),
        ));
    }
    out.push(case(
        "csv/valid",
        &CHECK_PROFILE,
        files("0.2,0.0"),
        Expect::Accepted,
    ));
}

fn start_cases(out: &mut Vec<Case>) {
    let p = |t: String| vec![(PROFILE, t)];
    // 50 mm at t = 0 without a fade: the first running cycle stepped the set-point 50 mm.
    let offset = |fi: &str, fo: &str, phase: &str| {
        format!(
            "duration = 2.0\nfade_in = {fi}\nfade_out = {fo}\n[[channel]]\ndof = \"x\"\n\
             type = \"sine\"\nfrequency = 0.5\nphase_deg = {phase}\ndisplacement = 0.05\n"
        )
    };
    out.push(case(
        "start/fade_in=0,offset=50mm",
        &CHECK_PROFILE,
        p(offset("0.0", "0.5", "90")),
        refused(&[PROFILE, "fade_in = 0", "starts 50.0 mm from home in x"]),
    ));
    out.push(case(
        "start/fade_in=0.001,offset=50mm",
        &CHECK_PROFILE,
        p(offset("0.001", "0.5", "90")),
        refused(&[PROFILE, "fade_in = 0.001", "starts 50.0 mm from home in x"]),
    ));
    out.push(case(
        "start/fade_out=0,offset=50mm",
        &CHECK_PROFILE,
        p(offset("0.5", "0.0", "90")),
        refused(&[PROFILE, "fade_out = 0", "ends 50.0 mm from home in x"]),
    ));
    out.push(case(
        "start/simulate,fade_in=0,offset=50mm",
        &["simulate", "--profile", "{dir}/p.toml"],
        p(offset("0.0", "0.5", "90")),
        refused(&[PROFILE, "fade_in = 0", "starts 50.0 mm from home in x"]),
    ));
    // A sine from phase 0 starts and ends at home by itself: no fade needed.
    out.push(case(
        "start/fade_in=0,at_home",
        &CHECK_PROFILE,
        p(offset("0.0", "0.0", "0")),
        Expect::Accepted,
    ));
    // `simulate` pre-checks as `run` does: half the swing outside the workspace ran 7.2 s
    // and came within 5.1 mm of S1–S3's end stops.
    out.push(case(
        "precheck/simulate,z=0.8m",
        &["simulate", "--profile", "{dir}/p.toml"],
        p(
            "duration = 10.0\n[[channel]]\ndof = \"z\"\ntype = \"sine\"\nfrequency = 0.1\n\
           displacement = 0.8\n"
                .to_string(),
        ),
        refused(&[PROFILE, "at t = ", "leaves the workspace"]),
    ));
}

/// A random test file (the system stage's, 100 Hz lines at 1 kHz here) with `from`
/// replaced by `to`. Its 2–10 Hz band holds only 2 lines at 1 kHz / 256 and is refused
/// by itself (`random.band`); 2–30 Hz holds 7, so each case is refused for its own value.
fn test_file(from: &str, to: &str) -> String {
    let base = include_str!("../../../../configs/tests/vm-random.toml").replacen(
        "band = [2.0, 10.0]",
        "band = [2.0, 30.0]",
        1,
    );
    assert!(base.contains(from), "{from}");
    base.replacen(from, to, 1)
}

fn vibration_cases(out: &mut Vec<Case>) {
    // Stored FRF headers: frame = 2^40 aborted (allocation of its lines).
    let frf = |frame: &str| {
        format!(
            "# shaketable FRF (H1): fs = 1000 Hz, frame = {frame}, averages = 12, \
             band = 1..40 Hz\nfrequency_hz\n"
        )
    };
    for (v, shown) in [
        ("1099511627776", "1099511627776"),
        ("131072", "131072"),
        ("1000", "1000"),
        ("4.5", "4.5"),
        ("1e300", "1000000000"),
    ] {
        out.push(case(
            &format!("frf/frame={v}"),
            &[
                "simulate",
                "--test",
                "{dir}/t.toml",
                "--frf",
                "{dir}/frf.csv",
                "--out",
                "{dir}/out",
            ],
            vec![("t.toml", test_file("", "")), ("frf.csv", frf(v))],
            refused(&["frf.csv:1", "frame = ", shown, "65536"]),
        ));
    }
    let t = |from: &str, to: &str| vec![("t.toml", test_file(from, to))];
    out.push(case(
        "test/levels.steps=1e7s",
        &CHECK_TEST,
        t("[[-6.0, 5.0], [0.0, 30.0]]", "[[-6.0, 5.0], [0.0, 1e7]]"),
        refused(&["t.toml", "levels.steps[1]", "[0, 10000000]", "3600 s"]),
    ));
    out.push(case(
        "test/levels.steps=sum>3600s",
        &CHECK_TEST,
        t(
            "[[-6.0, 5.0], [0.0, 30.0]]",
            "[[-6.0, 3000.0], [0.0, 3000.0]]",
        ),
        refused(&["t.toml", "levels.steps[1]", "[0, 3000]", "3600 s"]),
    ));
    out.push(case(
        "test/identification.averages=1e9",
        &CHECK_TEST,
        t("averages = 12", "averages = 1000000000"),
        refused(&["t.toml", "identification.averages", "1000000000", "10000"]),
    ));
    out.push(case(
        "test/random.averaging_frames=2^32",
        &CHECK_TEST,
        t("averaging_frames = 8", "averaging_frames = 4294967296"),
        refused(&["t.toml", "random.averaging_frames", "4294967296", "1000"]),
    ));
    out.push(case(
        "test/random.settle_frames=1e5",
        &CHECK_TEST,
        t("settle_frames = 3", "settle_frames = 100000"),
        refused(&["t.toml", "random.settle_frames", "100000", "1000"]),
    ));
    // Replication records: a last time of 1e12 aborted (resampling to 1e15 samples).
    let replication = |pre: &str| {
        format!(
            "schema_version = 1\nname = \"rep\"\ntype = \"replication\"\n\
             [identification]\nframe = 256\nband = [1.0, 40.0]\n\
             translation_psd_g2 = 1.25e-4\nrotation_psd = 3.1e-3\n\
             [replication]\nfile = \"rec.csv\"\ntranslation_unit = \"g\"\n\
             band = [1.5, 30.0]\nalpha = 0.8\niterations = 6\ntarget = 0.10\n{pre}"
        )
    };
    let record = |last: &str| {
        let mut s = String::from("time,x,y,z,roll,pitch,yaw\n");
        for i in 0..100 {
            s.push_str(&format!("{},0,0,0,0,0,0\n", i as f64 * 2e-3));
        }
        s.push_str(last);
        s.push('\n');
        s
    };
    for (v, shown) in [("1e12", "1000000000000"), ("3601", "3601")] {
        out.push(case(
            &format!("record/last_time={v}"),
            &CHECK_TEST,
            vec![
                ("t.toml", replication("")),
                ("rec.csv", record(&format!("{v},0,0,0,0,0,0"))),
            ],
            refused(&["rec.csv:102", &format!("time = {shown}"), "3600 s"]),
        ));
    }
    for key in ["pre_s", "post_s"] {
        out.push(case(
            &format!("record/replication.{key}=1e9"),
            &CHECK_TEST,
            vec![
                ("t.toml", replication(&format!("{key} = 1e9\n"))),
                ("rec.csv", record("0.2,0,0,0,0,0,0")),
            ],
            refused(&[
                "t.toml",
                &format!("replication.{key}"),
                "1000000000",
                "60 s",
            ]),
        ));
    }
}

fn grid_cases(out: &mut Vec<Case>) {
    // `workspace --grid 100000` aborted (10^10 map points).
    for v in ["100000", "1002", "4294967296", "0", "1"] {
        out.push(case(
            &format!("workspace/--grid={v}"),
            &["workspace", "--grid", v],
            Vec::new(),
            refused(&["--grid", v, "1001"]),
        ));
    }
    out.push(case(
        "workspace/--grid=3",
        &["workspace", "--grid", "3"],
        Vec::new(),
        Expect::Accepted,
    ));
}

/// Every size case.
pub fn cases() -> Vec<Case> {
    let mut out = Vec::new();
    profile_cases(&mut out);
    csv_cases(&mut out);
    start_cases(&mut out);
    vibration_cases(&mut out);
    grid_cases(&mut out);
    out
}
