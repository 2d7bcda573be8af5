//! The command line as a whole: `list` finds the stacks that run, `stop`
//! ends one and leaves the others, `logs` prints and follows a daemon's
//! log, `--json` prints one JSON document, the exit codes are the
//! documented ones (docs/cli.md), a closed stdout is no error, and
//! `--version`, `completions` and `man` say what the binary is.

use maglev_tests::{
    assert_closed_pipe_is_no_error, assert_nothing_left, scratch, spawn_run, supervisor,
    supervisor_ok, unique_name, wait_exit, wait_for,
};
use serde_json::Value;
use std::process::{Command, Stdio};
use std::time::Duration;

/// `supervisor ARGS`'s stdout as one JSON document (the whole of it).
fn json_of(args: &[&str]) -> Value {
    let out = supervisor_ok(args);
    serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
        panic!(
            "{args:?} printed no single JSON document ({e}): {}",
            String::from_utf8_lossy(&out.stdout)
        )
    })
}

/// The entry of `list --json` for stack `name`.
fn listed(name: &str) -> Option<Value> {
    let v = json_of(&["list", "--json"]);
    v["stacks"]
        .as_array()
        .expect("stacks")
        .iter()
        .find(|s| s["name"] == name)
        .cloned()
}

/// Stops stack `name` when dropped, so that a failed test leaves no
/// lock-step stack spinning for ever (a no-op once the stack has ended).
use maglev_tests::StopOnDrop;

fn code(args: &[&str]) -> (Option<i32>, String) {
    let out = supervisor(args);
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stderr).to_string(),
    )
}

#[test]
fn list_shows_two_stacks_and_stop_ends_one_only() {
    let (a, b) = (unique_name("list-a"), unique_name("list-b"));
    let lockstep = ["--clock", "lockstep"];
    let _stop = (StopOnDrop(a.clone()), StopOnDrop(b.clone()));
    let mut sup_a = spawn_run(&a, &lockstep);
    let mut sup_b = spawn_run(&b, &lockstep);
    for (name, sup) in [(&a, &sup_a), (&b, &sup_b)] {
        // Listed from its start; `running` once it answers ctl.
        assert!(listed(name).is_some(), "{name} is not listed");
        assert!(
            wait_for(
                || listed(name).is_some_and(|s| s["state"] == "running"),
                Duration::from_secs(10)
            ),
            "{name} is listed, never running"
        );
        let s = listed(name).unwrap_or_else(|| panic!("{name} is not listed"));
        assert_eq!(s["rig"], "suspension", "{s}");
        assert_eq!(s["kind"], "suspension", "{s}");
        assert_eq!(s["clock"], "lockstep", "{s}");
        assert_eq!(s["command"], "run", "{s}");
        assert_eq!(s["pid"], sup.id(), "{s}");
        let up = s["uptime_s"].as_f64().expect("uptime_s");
        assert!((0.0..600.0).contains(&up), "{s}");
    }
    let text = String::from_utf8_lossy(&supervisor_ok(&["list"]).stdout).to_string();
    assert!(text.starts_with("STACK"), "{text}");
    for name in [&a, &b] {
        let line = text
            .lines()
            .find(|l| l.starts_with(name.as_str()))
            .unwrap_or_else(|| panic!("no line of {name}: {text}"));
        assert!(
            line.contains("suspension (suspension)") && line.contains("lockstep"),
            "{line}"
        );
    }

    // `ctl status --json` (and `ctl --json status`): one object, the
    // documented fields.
    for args in [
        ["ctl", "--name", &a, "status", "--json"],
        ["ctl", "--name", &a, "--json", "status"],
    ] {
        let v = json_of(&args);
        assert_eq!(v["stack"], a.as_str(), "{v}");
        assert_eq!(
            (&v["rig"], &v["kind"], &v["clock"]),
            (
                &"suspension".into(),
                &"suspension".into(),
                &"lockstep".into()
            )
        );
        assert!(v["run_s"].is_number(), "{v}");
        assert!(v["values"]["gap_m"].is_number(), "{v}");
        assert!(v["set_by_ctl"].is_object(), "{v}");
        let procs = v["procs"].as_array().expect("procs");
        let names: Vec<&str> = procs.iter().filter_map(|p| p["name"].as_str()).collect();
        assert_eq!(names, ["plant-proc", "sensor-proc", "control-proc"], "{v}");
        for p in procs {
            assert!(p["pid"].is_u64() && p["restarts"].is_u64(), "{p}");
            assert_eq!(p["state"], "running", "{p}");
        }
    }
    let v = json_of(&["ctl", "--name", &a, "--json", "setpoint", "5.5mm"]);
    assert_eq!(
        (&v["ok"], &v["stack"]),
        (&Value::Bool(true), &a.as_str().into()),
        "{v}"
    );
    assert!(
        v["answer"].as_str().is_some_and(|t| t.contains("5.500 mm")),
        "{v}"
    );

    // `| head -1`, and a pipe closed before anything was written.
    let head = Command::new("bash")
        .args([
            "-o",
            "pipefail",
            "-c",
            "\"$0\" ctl --name \"$1\" status | head -1",
        ])
        .arg(maglev_tests::bin_dir().join("supervisor"))
        .arg(&a)
        .output()
        .expect("bash");
    let err = String::from_utf8_lossy(&head.stderr);
    assert!(head.status.success() && !err.contains("panicked"), "{err}");
    assert!(String::from_utf8_lossy(&head.stdout).starts_with(&format!("stack {a}:")));
    for args in [
        vec!["ctl", "--name", &a, "status"],
        vec!["ctl", "--name", &a, "status", "--json"],
        vec!["list"],
        vec!["list", "--json"],
    ] {
        assert_closed_pipe_is_no_error(&args);
    }

    // stop A: it ends, cleaned up; B runs on, listed and answering.
    let out = supervisor_ok(&["stop", "--name", &a]);
    let said = String::from_utf8_lossy(&out.stdout);
    assert!(
        said.contains(&format!(
            "stopped stack '{a}' (supervisor pid {})",
            sup_a.id()
        )),
        "{said}"
    );
    // `stop` returned once A's supervisor was gone: it has exited.
    let status = wait_exit(&mut sup_a, Duration::from_secs(2));
    assert!(status.success(), "A: {status}");
    assert_nothing_left(&a);
    assert!(listed(&a).is_none(), "A is still listed");
    assert!(listed(&b).is_some(), "B is no longer listed");
    let st = supervisor(&["ctl", "--name", &b, "status"]);
    assert!(
        st.status.success(),
        "B: {}",
        String::from_utf8_lossy(&st.stderr)
    );
    // A again: no such stack.
    let (c, err) = code(&["stop", "--name", &a]);
    assert_eq!(c, Some(4), "{err}");

    supervisor_ok(&["stop", "--name", &b]);
    assert!(wait_exit(&mut sup_b, Duration::from_secs(2)).success());
    assert_nothing_left(&b);
}

#[test]
fn a_stack_that_is_not_running_is_exit_4() {
    let name = unique_name("cli-none");
    for (args, says) in [
        (vec!["ctl", "--name", &name, "status"], "no stack named"),
        (
            vec!["ctl", "--name", &name, "--json", "stop"],
            "no stack named",
        ),
        (vec!["stop", "--name", &name], "no stack named"),
        (vec!["logs", "--name", &name], "no log of stack"),
        (vec!["logs", "--name", &name, "--follow"], "no log of stack"),
    ] {
        let (c, err) = code(&args);
        assert_eq!(c, Some(4), "{args:?}: {err}");
        assert!(err.contains(says) && err.contains(&name), "{args:?}: {err}");
    }
    assert_nothing_left(&name);
}

#[test]
fn refusals_are_1_and_usage_errors_2() {
    let name = unique_name("cli-codes");
    for (args, want) in [
        (vec!["run", "--name", &name, "--duration", "-1"], 1),
        (
            vec![
                "run",
                "--name",
                &name,
                "--clock",
                "sim",
                "--duration",
                "NaN",
            ],
            1,
        ),
        (vec!["run", "--name", "-x", "--duration", "1"], 1),
        (vec!["ctl", "--name", &name, "jump"], 1),
        (vec!["stop", "--name", &name, "--timeout", "-1"], 1),
        (vec!["design", "--rig", "/nonexistent/rig.toml"], 1),
        (vec!["run", "--bogus"], 2),
        (vec!["list", "--name", &name], 2),
        (vec!["nosuchcommand"], 2),
        (vec!["completions", "tcsh"], 2),
        // `--json` takes no file: that is `--json-out FILE` now.
        (vec!["latency", "--json", "r.json"], 2),
        (vec!["sweep", "--set", "magnet.mass_kg=5", "--json", "-"], 2),
    ] {
        let (c, err) = code(&args);
        assert_eq!(c, Some(want), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
    }
    assert_nothing_left(&name);
}

#[test]
fn reports_print_one_json_document() {
    let name = unique_name("cli-json");
    let v = json_of(&[
        "run",
        "--name",
        &name,
        "--clock",
        "lockstep",
        "--rt",
        "off",
        "--duration",
        "0.2",
        "--json",
    ]);
    assert_eq!(v["stack"], name.as_str(), "{v}");
    assert_eq!(
        (&v["kind"], &v["clock"]),
        (&"suspension".into(), &"lockstep".into())
    );
    assert_eq!(v["rows"], 1000, "{v}");
    assert_eq!(v["incomplete_rows"], 0, "{v}");
    assert!(v["peaks"]["gap_m"].is_number(), "{v}");
    assert_eq!(v["problems"], Value::Array(vec![]), "{v}");
    assert_nothing_left(&name);
    // The sim clock has no stack.
    let v = json_of(&["run", "--clock", "sim", "--duration", "0.1", "--json"]);
    assert!(v["stack"].is_null() && v["rows"] == 500, "{v}");

    let v = json_of(&["design", "--json"]);
    assert!(v["wn"].is_number(), "{v}");

    let dir = scratch("cli-json");
    let out = dir.join("s.json");
    let v = json_of(&[
        "sweep",
        "--set",
        "magnet.mass_kg=4.5,5.1",
        "--duration",
        "0.5",
        "--json",
        "--json-out",
        out.to_str().expect("utf-8"),
    ]);
    let file: Value = serde_json::from_str(&std::fs::read_to_string(&out).expect("--json-out"))
        .expect("JSON in the file");
    assert_eq!(v, file);
    assert_eq!(v["cases"].as_array().map(Vec::len), Some(2), "{v}");
    // --csv - and --json would mix two documents on stdout: refused.
    let (c, err) = code(&["sweep", "--set", "magnet.mass_kg=5", "--csv", "-", "--json"]);
    assert_eq!(c, Some(1), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// One kill in real time: the report is one JSON document, and its
/// verdict is the exit code (0 passed, 3 failed: a timing on a shared
/// host, so either may happen; they must agree).
#[test]
fn a_soak_reports_one_json_document_and_its_verdict_is_the_exit_code() {
    let name = unique_name("cli-soak");
    let _stop = StopOnDrop(name.clone());
    let out = supervisor(&[
        "soak",
        "--name",
        &name,
        "--kills",
        "1",
        "--interval",
        "1.5",
        "--rt",
        "off",
        "--json",
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    let v: Value = serde_json::from_slice(&out.stdout)
        .unwrap_or_else(|e| panic!("no single JSON document ({e}): {err}"));
    assert_eq!(v["kills"], 1, "{v}");
    for key in [
        "recovered",
        "recovery_p99_s",
        "healthy_children_killed",
        "face_hits",
        "files_left",
        "each",
    ] {
        assert!(v.get(key).is_some(), "no {key}: {v}");
    }
    let want = if v["passed"] == true {
        Some(0)
    } else {
        Some(3)
    };
    assert_eq!(out.status.code(), want, "{v}\n{err}");
    assert_nothing_left(&name);
}

#[test]
fn logs_prints_and_follows_a_daemon_until_it_ends() {
    let name = unique_name("cli-logs");
    let pid_file = std::env::temp_dir().join(format!("maglev-test-{name}.pid"));
    let log = std::path::PathBuf::from(format!("/tmp/maglev/{name}.log"));
    let _stop = StopOnDrop(name.clone());
    supervisor_ok(&[
        "run",
        "--daemon",
        "--name",
        &name,
        "--clock",
        "lockstep",
        "--rt",
        "off",
        "--pid-file",
        pid_file.to_str().expect("utf-8"),
    ]);
    assert!(
        wait_for(|| listed(&name).is_some(), Duration::from_secs(10)),
        "the daemon is not listed"
    );
    let mut follow = Command::new(maglev_tests::bin_dir().join("supervisor"))
        .args(["logs", "--name", &name, "--follow"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("logs --follow");
    let first =
        String::from_utf8_lossy(&supervisor_ok(&["logs", "--name", &name]).stdout).to_string();
    assert!(first.contains(&format!("stack '{name}'")), "{first}");
    assert_closed_pipe_is_no_error(&["logs", "--name", &name]);
    supervisor_ok(&["stop", "--name", &name]);
    // --follow ends by itself once the stack has, with the run's summary.
    let status = wait_exit(&mut follow, Duration::from_secs(10));
    let out = follow.wait_with_output().expect("logs output");
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(text.starts_with(&first), "{text}");
    assert!(text.contains("ticks recorded"), "{text}");
    assert_nothing_left(&name);
    let _ = std::fs::remove_file(&log);
}

#[test]
fn version_completions_and_man_pages() {
    let v = String::from_utf8_lossy(&supervisor_ok(&["--version"]).stdout).to_string();
    assert!(
        v.starts_with(&format!("supervisor {}", env!("CARGO_PKG_VERSION"))),
        "{v}"
    );
    for shell in ["bash", "zsh", "fish"] {
        let out = supervisor_ok(&["completions", shell]);
        let script = String::from_utf8_lossy(&out.stdout);
        for sub in [
            "run",
            "list",
            "stop",
            "logs",
            "ctl",
            "monitor",
            "completions",
        ] {
            assert!(script.contains(sub), "{shell}: no {sub}");
        }
        assert!(script.contains("json-out"), "{shell}: no --json-out");
    }
    assert_closed_pipe_is_no_error(&["completions", "bash"]);
    let page = String::from_utf8_lossy(&supervisor_ok(&["man"]).stdout).to_string();
    assert!(page.contains(".TH supervisor 1"), "{page}");
    let dir = scratch("cli-man");
    supervisor_ok(&["man", "--out", dir.to_str().expect("utf-8")]);
    for name in [
        "supervisor",
        "supervisor-run",
        "supervisor-list",
        "supervisor-stop",
        "supervisor-logs",
    ] {
        let p = dir.join(format!("{name}.1"));
        let roff = std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
        assert!(roff.contains(&format!(".TH {name} 1")), "{name}: {roff}");
        assert!(roff.contains(".SH NAME"), "{name}");
    }
    // The hidden hop probe has no page, nor clap's `help`.
    assert!(!dir.join("supervisor-hop-probe.1").exists());
    assert!(!dir.join("supervisor-help.1").exists());
    let _ = std::fs::remove_dir_all(&dir);
}

/// `run --set PATH=VALUE` changes the rig for the run, in every clock
/// alike (the children load the changed rig); a misspelt path or a value
/// that is not a number is refused before anything starts.
#[test]
fn run_set_changes_the_rig_for_every_clock() {
    let dir = scratch("run-set");
    let record = |tag: &str, extra: &[&str]| -> Vec<u8> {
        let csv = dir.join(format!("{tag}.csv"));
        let name = unique_name(&format!("set{tag}"));
        let mut args = vec![
            "run",
            "--name",
            &name,
            "--rt",
            "off",
            "--duration",
            "0.4",
            "--record",
        ];
        let path = csv.to_str().expect("utf-8").to_string();
        args.push(&path);
        args.extend_from_slice(extra);
        let out = supervisor(&args);
        assert!(
            out.status.success(),
            "{tag}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        std::fs::read(&csv).expect("recording")
    };
    let set = ["--set", "magnet.mass_kg=6"];
    let lockstep = record("lock", &[&["--clock", "lockstep"][..], &set[..]].concat());
    let sim = record("sim", &[&["--clock", "sim"][..], &set[..]].concat());
    let default = record("default", &["--clock", "sim"]);
    assert!(lockstep == sim, "lock-step and sim differ with --set");
    assert!(lockstep != default, "--set changed nothing");
    for (bad, says) in [
        ("magnet.mas_kg=6", "unknown field `mas_kg`"),
        ("magnet.mass_kg=6kg", "'6kg' is not a number"),
        ("magnet.mass_kg", "expected PATH=VALUES"),
        ("magnet.mass_kg=5,6", "one value per path"),
        (
            "magnet.mass_kg=-1",
            "magnet.mass_kg = -1 must be a positive",
        ),
    ] {
        maglev_tests::assert_refused(
            &["run", "--clock", "sim", "--duration", "0.1", "--set", bad],
            says,
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// `MAGLEV_STACK` names the stack of every subcommand without `--name`:
/// `run` starts it under that name, `ctl` and `stop` reach it, and a bad
/// name from the environment is refused as one from `--name` is.
#[test]
fn the_environment_names_the_stack_where_name_is_not_given() {
    let name = unique_name("env");
    let _stop = StopOnDrop(name.clone());
    let with_env = |args: &[&str]| {
        let mut c = Command::new(maglev_tests::bin_dir().join("supervisor"));
        c.args(args).env(maglev_stack::STACK_ENV, &name);
        c
    };
    let mut sup = with_env(&["run", "--clock", "lockstep", "--rt", "off"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("start supervisor");
    assert!(
        wait_for(
            || maglev_tests::children_of(&name).len() == 3,
            Duration::from_secs(20)
        ),
        "no stack {name} started from the environment's name"
    );
    let status = wait_for(
        || {
            let out = with_env(&["ctl", "status", "--json"])
                .output()
                .expect("ctl");
            serde_json::from_slice::<Value>(&out.stdout).is_ok_and(|v| v["stack"] == name.as_str())
        },
        Duration::from_secs(20),
    );
    assert!(status, "ctl status without --name did not reach {name}");
    // --name still wins over the environment.
    let out = with_env(&["stop", "--name", "no-such-stack-here"])
        .output()
        .expect("stop");
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("no-such-stack-here"),
        "{out:?}"
    );
    let out = with_env(&["stop"]).output().expect("stop");
    assert!(out.status.success(), "{out:?}");
    assert!(wait_exit(&mut sup, Duration::from_secs(30)).success());
    assert_nothing_left(&name);
    let bad = Command::new(maglev_tests::bin_dir().join("supervisor"))
        .args(["stop"])
        .env(maglev_stack::STACK_ENV, "bad/name")
        .output()
        .expect("stop");
    let err = String::from_utf8_lossy(&bad.stderr);
    assert_eq!(bad.status.code(), Some(1), "{err}");
    assert!(err.contains("\"bad/name\""), "{err}");
}

/// `run --noise-seed` is the sensor noise seed, as in `sweep`; `--seed` is
/// the same flag: the same seed gives the same recording, another seed
/// another one.
#[test]
fn noise_seed_and_seed_are_one_flag_of_run() {
    let dir = scratch("noise-seed");
    let record = |flag: &str, seed: &str| {
        let path = dir.join(format!("{}-{seed}.csv", flag.trim_start_matches('-')));
        let p = path.to_str().expect("utf-8");
        supervisor_ok(&[
            "run",
            "--clock",
            "sim",
            "--duration",
            "0.2",
            flag,
            seed,
            "--record",
            p,
        ]);
        std::fs::read(&path).expect("the recording")
    };
    let a = record("--noise-seed", "3");
    assert_eq!(a, record("--seed", "3"));
    assert_ne!(a, record("--noise-seed", "4"));
    std::fs::remove_dir_all(&dir).expect("remove the scratch directory");
}
