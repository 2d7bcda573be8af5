//! Live changes of the controller (`ctl controller`, `ctl set`, `ctl
//! controller load`) in real time: the suspension switches between two
//! designs without a touch-down, each switch's first command equals the
//! last one before it, each is an event, and a controller that does not
//! stabilise the plant is refused with nothing changed.

use maglev_tests::{
    assert_nothing_left, bin_dir, read_events, read_recording, scratch, supervisor, unique_name,
    wait_exit, wait_rig_time, window,
};
use std::process::{Command, Stdio};
use std::time::Duration;

fn ctl(name: &str, words: &[&str]) -> (bool, String) {
    let mut args = vec!["ctl", "--name", name];
    args.extend_from_slice(words);
    let out = supervisor(&args);
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    (out.status.success(), text)
}

#[test]
fn the_suspension_switches_between_two_designs_bumplessly_in_real_time() {
    let dir = scratch("switch");
    let k = dir.join("k.toml");
    let k = k.to_str().expect("utf-8");
    let out = supervisor(&["design", "--rig", "suspension", "--out", k]);
    assert!(out.status.success(), "design --out: {out:?}");
    let csv = dir.join("run.csv");
    let name = unique_name("switch");
    let mut sup = Command::new(bin_dir().join("supervisor"))
        .args([
            "run",
            "--name",
            &name,
            "--rig",
            "suspension",
            "--duration",
            "5",
        ])
        .args(["--record", csv.to_str().expect("utf-8")])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("start supervisor");
    assert!(
        wait_rig_time(&name, 1.5, Duration::from_secs(120)),
        "the run did not reach 1.5 s"
    );
    let (ok, said) = ctl(&name, &["controller"]);
    assert!(
        ok && said.contains("the rig's built-in controller since the start"),
        "{said}"
    );
    // Unstable with the linearised plant: refused, nothing changed.
    let (ok, said) = ctl(&name, &["set", "law.k", "-1e6"]);
    assert!(
        !ok && said.contains("unstable") && said.contains("nothing changed"),
        "{said}"
    );
    let (ok, said) = ctl(&name, &["set", "law.nope", "1"]);
    assert!(!ok && said.contains("unknown field `nope`"), "{said}");
    // The first design: Table 2's gains, the position gain 20 % up.
    let (ok, said) = ctl(&name, &["set", "law.k", "3.216e4"]);
    assert!(ok && said.contains("switching to"), "{said}");
    assert!(wait_rig_time(&name, 2.5, Duration::from_secs(120)));
    let (ok, said) = ctl(&name, &["controller"]);
    assert!(ok && said.contains("with law.k = 32160 since"), "{said}");
    // A monitor shows the switch as the run's newest event.
    let seen = supervisor(&["monitor", "--name", &name, "--json", "--duration", "0.3"]);
    let last = String::from_utf8_lossy(&seen.stdout)
        .lines()
        .last()
        .map(str::to_string)
        .unwrap_or_default();
    let last: serde_json::Value = serde_json::from_str(&last).expect("a monitor line");
    assert!(
        last["last_event"].as_str().is_some_and(|e| e.contains(
            "control-proc: switched to the rig's built-in controller with law.k = 32160"
        )),
        "{last}"
    );
    // The second: the design's own file.
    let (ok, said) = ctl(&name, &["controller", "load", k]);
    assert!(ok, "{said}");
    let status = wait_exit(&mut sup, Duration::from_secs(120));
    assert!(status.success(), "the run failed");
    assert_nothing_left(&name);

    let events: Vec<_> = read_events(&csv)
        .into_iter()
        .filter(|e| e.2.starts_with("switched to"))
        .collect();
    assert_eq!(events.len(), 2, "{events:?}");
    assert!(events[1].2.contains(k), "{events:?}");
    let rec = read_recording(&csv);
    let (t, u) = (
        maglev_tests::column(&rec, "t_s"),
        maglev_tests::column(&rec, "command_v"),
    );
    // In real time a stall of the host may cost the plant ticks (their
    // rows are missing) or a command its latch (its row has none): the
    // jump is taken between the rows with commands on either side of the
    // switch, and a change over k ticks is held to k ticks' worth.
    let period = 2e-4;
    let commanded: Vec<(f64, f64)> = t
        .iter()
        .zip(u)
        .filter(|(_, u)| u.is_finite())
        .map(|(t, u)| (*t, *u))
        .collect();
    let ticks = |i: usize| ((commanded[i + 1].0 - commanded[i].0) / period).round();
    for (t_switch, _, what) in &events {
        let at = commanded
            .iter()
            .position(|(t, _)| *t > t_switch - 1e-9)
            .unwrap_or_else(|| panic!("no command from the switch on: {what}"));
        assert!(at > 500, "{what}: the switch is within 0.1 s of the start");
        // The largest change of one tick over the 0.1 s before it.
        let normal = (at - 500..at - 1)
            .filter(|&i| ticks(i) == 1.0)
            .map(|i| (commanded[i + 1].1 - commanded[i].1).abs())
            .fold(0.0f64, f64::max);
        let spanned = ticks(at - 1);
        assert!(
            spanned <= 50.0,
            "{what}: {spanned} ticks without a command at the switch"
        );
        let jump = (commanded[at].1 - commanded[at - 1].1).abs();
        assert!(
            jump <= spanned * normal,
            "{what}: the command jumps {jump} V over {spanned} tick(s) at the switch, more \
             than that many ticks' {normal} V"
        );
    }
    let gap = window(&rec, "gap_m", 0.5, 5.0);
    let (lo, hi) = gap
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), g| (a.min(*g), b.max(*g)));
    assert!(
        lo > 5.5e-3 && hi < 6.5e-3,
        "the gap left 6 ± 0.5 mm: {lo} .. {hi}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
