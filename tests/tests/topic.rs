//! `supervisor topic`: a running stack's topics, their rates counted by a
//! subscriber of the tool's own (rates are not asserted: this host is
//! shared; that samples arrive is), and their samples shown by field.

use maglev_tests::{
    assert_nothing_left, spawn_run, supervisor, unique_name, wait_exit, StopOnDrop,
};
use serde_json::Value;
use std::time::Duration;

fn json(args: &[&str]) -> Value {
    let out = supervisor(args);
    assert!(out.status.success(), "{args:?}: {out:?}");
    serde_json::from_slice(&out.stdout).unwrap_or_else(|e| panic!("{args:?}: {e}: {out:?}"))
}

#[test]
fn topic_lists_a_stacks_topics_and_counts_their_samples() {
    let name = unique_name("topic");
    let _stop = StopOnDrop(name.clone());
    let mut sup = spawn_run(&name, &[]);
    let v = json(&["topic", "list", "--name", &name, "--json"]);
    assert_eq!(v["kind"], "suspension", "{v}");
    let topics = v["topics"].as_array().expect("topics");
    let names: Vec<&str> = topics.iter().filter_map(|t| t["name"].as_str()).collect();
    for t in [
        "suspension/state",
        "suspension/measurement",
        "suspension/command",
        "telemetry",
    ] {
        assert!(names.contains(&t), "{t}: {v}");
    }
    for topic in ["suspension/measurement", "telemetry"] {
        let r = json(&[
            "topic",
            "hz",
            topic,
            "--name",
            &name,
            "--duration",
            "0.5",
            "--json",
        ]);
        assert_eq!(r["topic"], topic, "{r}");
        assert!(r["samples"].as_u64().is_some_and(|n| n > 0), "{r}");
        assert!(r["rate_hz"].as_f64().is_some_and(|hz| hz > 0.0), "{r}");
    }
    // Three measurements, one JSON line each, by the sample's own fields.
    let out = supervisor(&[
        "topic",
        "echo",
        "suspension/measurement",
        "--count",
        "3",
        "--json",
        "--name",
        &name,
    ]);
    assert!(out.status.success(), "{out:?}");
    let lines: Vec<Value> = String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("{e}: {l}")))
        .collect();
    assert_eq!(lines.len(), 3, "{lines:?}");
    for v in &lines {
        // The gap the sensors read, within the rig's 0-20 mm.
        let gap = v["gap_m"].as_f64().unwrap_or(f64::NAN);
        assert!(gap > 0.0 && gap < 0.02, "{v}");
    }
    assert!(
        lines
            .windows(2)
            .all(|w| w[1]["seq"].as_u64() > w[0]["seq"].as_u64()),
        "{lines:?}"
    );
    // A loop's statistics come as their quantiles, as text: a document
    // and a separator per sample.
    let out = supervisor(&[
        "topic",
        "echo",
        "stats/plant",
        "--count",
        "1",
        "--name",
        &name,
    ]);
    assert!(out.status.success(), "{out:?}");
    let text = String::from_utf8_lossy(&out.stdout);
    let doc = text
        .strip_suffix("---\n")
        .unwrap_or_else(|| panic!("{text}"));
    let v: Value = serde_json::from_str(doc).unwrap_or_else(|e| panic!("{e}: {text}"));
    assert!(v["wakeup"]["count"].as_u64().is_some(), "{v}");
    assert_eq!(v["trigger"], "timer", "{v}");
    // Nothing more than asked for, and no count of nothing.
    let out = supervisor(&[
        "topic",
        "echo",
        "telemetry",
        "--count",
        "0",
        "--name",
        &name,
    ]);
    assert_eq!(out.status.code(), Some(1), "{out:?}");
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("--count 0"),
        "{out:?}"
    );
    let out = supervisor(&["topic", "hz", "no/such", "--name", &name]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(
        err.contains("'no/such' is not a topic") && err.contains("suspension/command"),
        "{err}"
    );
    assert!(supervisor(&["stop", "--name", &name]).status.success());
    assert!(wait_exit(&mut sup, Duration::from_secs(30)).success());
    assert_nothing_left(&name);
    let out = supervisor(&["topic", "list", "--name", &name]);
    assert_eq!(out.status.code(), Some(4), "{out:?}");
}
