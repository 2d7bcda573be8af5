//! The conformance suite: what every registered rig must do, run for each
//! built-in rig file the registry lists (`maglev::rigs::registry::BUILT_IN`),
//! so that a new kind is held to it by its registration alone.
//!
//! - four processes in lock-step give exactly the one-process reference
//!   loop's recording, and `--clock sim` the same bytes;
//! - the recording's columns are the rig's own;
//! - a rig file with an unknown section or a NaN is refused, naming it;
//! - a real-time stack answers `monitor --json` at the telemetry rate and
//!   `ctl status --json` with the rig's columns and processes, and `ctl
//!   stop` ends it cleanly;
//! - a soak's `kill -9` of its children is answered by restarts whose
//!   children serve samples again.

use maglev::rigs::reference;
use maglev::rigs::registry::{AnyRig, RigVisitor, BUILT_IN};
use maglev::rigs::{ControllerChoice, Drive, Rig};
use maglev_tests::{read_recording, run_ok, scratch, supervisor, unique_name, wait_exit, wait_for};
use serde_json::Value;
use std::process::{Command, Stdio};
use std::time::Duration;

const SEED: &str = "5";
const TICKS: u64 = 1500;

/// The one-process reference's recording of `TICKS` ticks with the rig's
/// own drive, as `--record FILE.csv` writes it.
struct ReferenceCsv;

impl RigVisitor for ReferenceCsv {
    type Output = (Vec<u8>, f64);

    fn visit<R: Rig>(self, rig: R) -> Self::Output {
        let drive = |k: u64| Drive {
            tick: k,
            ..rig.initial_drive()
        };
        let rows = reference::run(&rig, &ControllerChoice::default(), Some(5), drive, TICKS)
            .expect("the reference loop runs");
        let mut text = R::COLUMNS.join(",");
        text.push('\n');
        for r in &rows {
            maglev::record::write_csv(r, &mut text);
        }
        (text.into_bytes(), rig.period_s())
    }
}

fn columns(name: &str) -> Vec<&'static str> {
    let rig = AnyRig::load(name).expect("built-in rig");
    maglev::rigs::registry::Presentation::for_kind(rig.kind())
        .columns
        .to_vec()
}

#[test]
fn every_rig_in_lockstep_and_in_sim_equals_the_reference_loop() {
    let _beside = maglev_tests::beside();
    let dir = scratch("conformance");
    for (name, _) in BUILT_IN {
        let (want, period_s) = AnyRig::load(name).expect("rig").visit(ReferenceCsv);
        let seconds = format!("{}", TICKS as f64 * period_s);
        let mut files = vec![];
        for clock in ["lockstep", "sim"] {
            let csv = dir.join(format!("{name}-{clock}.csv"));
            run_ok(
                &unique_name(&format!("cf{clock}")),
                &[
                    "--rig",
                    name,
                    "--clock",
                    clock,
                    "--duration",
                    &seconds,
                    "--seed",
                    SEED,
                    "--record",
                    csv.to_str().expect("utf-8"),
                ],
            );
            let rec = read_recording(&csv);
            assert_eq!(rec.columns, columns(name), "{name} {clock}");
            files.push(std::fs::read(&csv).expect("recording"));
        }
        assert!(
            files[0] == want,
            "{name}: lock-step differs from the reference loop"
        );
        assert!(
            files[1] == want,
            "{name}: --clock sim differs from the reference loop"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// The reference loop's recording with a controller file.
struct ReferenceWith(String);

impl RigVisitor for ReferenceWith {
    type Output = Vec<Vec<f64>>;

    fn visit<R: Rig>(self, rig: R) -> Self::Output {
        let drive = |k: u64| Drive {
            tick: k,
            ..rig.initial_drive()
        };
        let choice = ControllerChoice { file: Some(self.0) };
        reference::run(&rig, &choice, Some(5), drive, TICKS).expect("the reference loop runs")
    }
}

/// `design --out` writes a rig's built-in controller as a controller
/// file, and that file runs as the built-in controller does, bit for bit;
/// `rig check` accepts it. Every rig writes one.
#[test]
fn every_rigs_design_out_runs_as_its_built_in_controller() {
    let _beside = maglev_tests::beside();
    let dir = scratch("design-out");
    let mut wrote = vec![];
    for (name, _) in BUILT_IN {
        let path = dir.join(format!("{name}.toml"));
        let path_s = path.to_str().expect("utf-8");
        let out = supervisor(&["design", "--rig", name, "--out", path_s]);
        assert!(
            out.status.success(),
            "{name}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        wrote.push(*name);
        let rig = AnyRig::load(name).expect("rig");
        let built_in = rig.clone().visit(ReferenceCsvRows);
        let from_file = rig.visit(ReferenceWith(path_s.to_string()));
        assert!(
            built_in.len() == from_file.len()
                && built_in
                    .iter()
                    .zip(&from_file)
                    .all(|(a, b)| a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())),
            "{name}: the design's file does not run as the built-in controller"
        );
        let out = supervisor(&["rig", "check", name, path_s, "--json"]);
        assert!(
            out.status.success(),
            "{name}: rig check refused its own file"
        );
    }
    assert_eq!(wrote, ["suspension", "pushpull", "bearing", "ball"]);
    let _ = std::fs::remove_dir_all(&dir);
}

/// The reference loop's rows with the built-in controller.
struct ReferenceCsvRows;

impl RigVisitor for ReferenceCsvRows {
    type Output = Vec<Vec<f64>>;

    fn visit<R: Rig>(self, rig: R) -> Self::Output {
        let drive = |k: u64| Drive {
            tick: k,
            ..rig.initial_drive()
        };
        reference::run(&rig, &ControllerChoice::default(), Some(5), drive, TICKS)
            .expect("the reference loop runs")
    }
}

/// The first number of a rig file's TOML, by its dotted path.
fn first_number(table: &toml::Table, prefix: &str) -> Option<String> {
    for (k, v) in table {
        let path = if prefix.is_empty() {
            k.clone()
        } else {
            format!("{prefix}.{k}")
        };
        match v {
            toml::Value::Float(_) => return Some(path),
            toml::Value::Table(t) => {
                if let Some(p) = first_number(t, &path) {
                    return Some(p);
                }
            }
            _ => {}
        }
    }
    None
}

#[test]
fn every_rig_refuses_an_unknown_section_and_a_nan_naming_them() {
    let _beside = maglev_tests::beside();
    for (name, text) in BUILT_IN {
        let e = AnyRig::parse(&format!("{text}\n[colour]\nred = 1\n"), name)
            .expect_err("an unknown section")
            .to_string();
        assert!(e.contains("colour"), "{name}: {e}");
        let mut table: toml::Table = toml::from_str(text).expect("TOML");
        let path = first_number(&table, "").expect("a number in the rig file");
        let (section, key) = path.rsplit_once('.').expect("a field in a section");
        let t = section.split('.').fold(&mut table, |t, s| {
            t.get_mut(s).and_then(|v| v.as_table_mut()).expect("table")
        });
        t.insert(key.to_string(), toml::Value::Float(f64::NAN));
        let bad = toml::to_string(&table).expect("TOML");
        let e = AnyRig::parse(&bad, name).expect_err("a NaN").to_string();
        assert!(
            e.contains(&path) || e.contains(key),
            "{name}: {path} = nan: {e}"
        );
    }
}

#[test]
fn every_rig_answers_monitor_and_ctl_and_recovers_from_kill_9() {
    let _alone = maglev_tests::alone();
    for (rig, _) in BUILT_IN {
        let cols = columns(rig);
        let name = unique_name("cfrt");
        let mut sup = Command::new(maglev_tests::bin_dir().join("supervisor"))
            .args([
                "run",
                "--name",
                &name,
                "--rig",
                rig,
                "--rt",
                "off",
                "--duration",
                "30",
            ])
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("start supervisor");
        let status = |json: bool| {
            let mut args = vec!["ctl", "--name", &name, "status"];
            if json {
                args.push("--json");
            }
            supervisor(&args)
        };
        assert!(
            wait_for(|| status(false).status.success(), Duration::from_secs(15)),
            "{rig}: the stack never answered status"
        );
        // 100 samples, 1 s at the monitor's 100 Hz, however long a loaded
        // host takes to send them (a late drive tick skips ahead): the
        // test does not measure that.
        let out = supervisor(&[
            "monitor",
            "--name",
            &name,
            "--json",
            "--count",
            "100",
            "--duration",
            "120",
        ]);
        assert!(
            out.status.success(),
            "{rig}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let lines: Vec<Value> = String::from_utf8_lossy(&out.stdout)
            .lines()
            .map(|l| serde_json::from_str(l).expect("a JSON line"))
            .collect();
        assert_eq!(lines.len(), 100, "{rig}: --count 100");
        for v in &lines {
            assert_eq!(v["rig"], *rig);
            for c in &cols {
                assert!(v.get(*c).is_some(), "{rig}: monitor lacks {c} in {v}");
            }
        }
        let t: Vec<f64> = lines.iter().filter_map(|v| v["t_s"].as_f64()).collect();
        assert!(t.windows(2).all(|w| w[1] >= w[0]), "{rig}: time goes back");
        let kind = AnyRig::load(rig).expect("rig").kind().as_str();
        let v: Value = serde_json::from_slice(&status(true).stdout).expect("status JSON");
        assert_eq!(v["kind"], kind);
        assert_eq!(v["clock"], "realtime");
        for c in &cols {
            assert!(
                v["values"].get(*c).is_some(),
                "{rig}: status lacks {c}: {v}"
            );
        }
        let procs = v["procs"].as_array().expect("procs");
        assert_eq!(procs.len(), 3);
        assert!(procs.iter().all(|p| p["state"] == "running"), "{v}");
        // The text form names the kind too.
        let text = String::from_utf8_lossy(&status(false).stdout).to_string();
        assert!(text.contains(&format!("({kind})")), "{text}");
        assert!(supervisor(&["ctl", "--name", &name, "stop"])
            .status
            .success());
        assert!(
            wait_exit(&mut sup, Duration::from_secs(20)).success(),
            "{rig}"
        );
        assert!(
            maglev_tests::children_of(&name).is_empty(),
            "{rig}: children left"
        );
        maglev_tests::assert_nothing_left(&name);

        // Two kills, each answered by a restart whose child serves
        // samples again; no healthy child blamed, no face hit, nothing
        // left. (Whether the rig is back on its reference is the soak's
        // own judgement, `recovered`, which depends on the rig's run.)
        let dir = scratch("conformance-soak");
        let report = dir.join(format!("{rig}.json"));
        let name = unique_name("cfsk");
        let out = supervisor(&[
            "soak",
            "--rig",
            rig,
            "--name",
            &name,
            "--rt",
            "off",
            "--kills",
            "2",
            "--interval",
            "2..3",
            "--json-out",
            report.to_str().expect("utf-8"),
        ]);
        let log = String::from_utf8_lossy(&out.stderr).to_string();
        let v: Value = serde_json::from_slice(&std::fs::read(&report).expect("soak report"))
            .expect("soak JSON");
        assert_eq!(v["kills"], 2, "{rig}: {v}");
        let killed: Vec<&str> = log
            .lines()
            .filter_map(|l| {
                l.split(": killed by fault injection")
                    .next()
                    .filter(|_| l.contains("killed by fault injection"))
            })
            .filter_map(|l| l.split_whitespace().last())
            .collect();
        assert_eq!(killed.len(), 2, "{rig}: {log}");
        for child in &killed {
            assert!(
                log.contains(&format!("{child}: restarting")),
                "{rig}: {child} not restarted: {log}"
            );
            assert!(
                log.contains(&format!("{child}: recovered: sample")),
                "{rig}: {child} never served again: {log}"
            );
        }
        assert_eq!(v["healthy_children_killed"], 0, "{rig}: {v}");
        assert_eq!(v["face_hits"], 0, "{rig}: {v}");
        assert_eq!(
            v["files_left"].as_array().map(Vec::len),
            Some(0),
            "{rig}: {v}"
        );
        maglev_tests::assert_nothing_left(&name);
        let _ = std::fs::remove_dir_all(&dir);
    }
}

/// `rig show` prints each rig's controller interface, and docs/controllers.md
/// holds what it prints; `rig list` names every built-in rig; a rig that
/// does not exist is refused.
#[test]
fn every_rigs_interface_is_in_docs_controllers_md() {
    let _beside = maglev_tests::beside();
    let doc = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/controllers.md"),
    )
    .expect("docs/controllers.md");
    for (name, _) in BUILT_IN {
        let out = supervisor(&["rig", "show", name]);
        assert!(out.status.success(), "{name}");
        let text = String::from_utf8_lossy(&out.stdout);
        let indented: String = text.lines().map(|l| format!("    {l}\n")).collect();
        assert!(
            doc.contains(&indented),
            "docs/controllers.md lacks, or differs from:\n{indented}"
        );
        let out = supervisor(&["rig", "show", name, "--json"]);
        let v: Value = serde_json::from_slice(&out.stdout).expect("rig show --json");
        assert_eq!(v["rig"], *name);
        assert!(
            v["measurements"].as_array().is_some_and(|m| !m.is_empty()),
            "{v}"
        );
    }
    let out = supervisor(&["rig", "list", "--json"]);
    let names: Vec<String> = String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(|l| {
            serde_json::from_str::<Value>(l).expect("JSON")["name"]
                .as_str()
                .unwrap_or("")
                .to_string()
        })
        .collect();
    assert_eq!(
        names,
        BUILT_IN
            .iter()
            .map(|(n, _)| n.to_string())
            .collect::<Vec<_>>()
    );
    maglev_tests::assert_refused(&["rig", "show", "nosuch"], "no rig named 'nosuch'");
}
