//! `supervisor doctor`: every check, once, in the documented order, each
//! with its fix where it is not ok; the exit code says whether real time
//! can be had; and a user without SCHED_FIFO and locked memory is told so.

use maglev_stack::machine::CHECKS;
use maglev_tests::{as_nobody, supervisor};
use serde_json::Value;

fn checks(out: &std::process::Output) -> Value {
    serde_json::from_slice(&out.stdout)
        .unwrap_or_else(|e| panic!("doctor --json printed no JSON ({e}): {out:?}"))
}

#[test]
fn doctor_reports_every_check_and_exits_by_them() {
    let out = supervisor(&["doctor", "--json"]);
    let v = checks(&out);
    let list = v["checks"].as_array().expect("checks");
    let names: Vec<&str> = list.iter().filter_map(|c| c["name"].as_str()).collect();
    assert_eq!(names, CHECKS, "{v}");
    for c in list {
        let status = c["status"].as_str().expect("status");
        assert!(["ok", "warn", "fail"].contains(&status), "{c}");
        assert_eq!(c["fix"] == "", status == "ok", "a fix where not ok: {c}");
        assert!(c["detail"].as_str().is_some_and(|d| !d.is_empty()), "{c}");
    }
    let failed = list.iter().any(|c| c["status"] == "fail");
    assert_eq!(v["ok"], !failed, "{v}");
    assert_eq!(
        out.status.code(),
        Some(if failed { 1 } else { 0 }),
        "{out:?}"
    );
    // The table says the same, one line per check.
    let text = supervisor(&["doctor"]);
    let t = String::from_utf8_lossy(&text.stdout);
    for name in CHECKS {
        assert!(t.lines().any(|l| l.starts_with(name)), "{name}: {t}");
    }
    assert_eq!(text.status.code(), out.status.code());
}

#[test]
fn a_user_without_real_time_rights_is_told_what_to_change() {
    let Some(out) = as_nobody(&["doctor", "--json"]) else {
        eprintln!("not root or no setpriv: doctor as another user is not tried");
        return;
    };
    let v = checks(&out);
    let status = |name: &str| {
        v["checks"]
            .as_array()
            .and_then(|l| l.iter().find(|c| c["name"] == name))
            .map(|c| (c["status"].clone(), c["fix"].clone()))
            .unwrap_or_else(|| panic!("no check {name}: {v}"))
    };
    let (fifo, fix) = status("sched_fifo");
    assert_eq!(fifo, "fail", "{v}");
    assert!(
        fix.as_str().is_some_and(|f| f.contains("CAP_SYS_NICE")),
        "{v}"
    );
    assert_eq!(v["ok"], false);
    assert_eq!(out.status.code(), Some(1), "{out:?}");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("cannot give the loops real time") && err.contains("sched_fifo"),
        "{err}"
    );
}
