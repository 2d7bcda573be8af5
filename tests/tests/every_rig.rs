//! Every rig gets every feature of the stack, checked here rig by rig
//! where the rig's own physics says what working means (the generic
//! checks of every registered rig are in `conformance.rs`): `run` in
//! lock-step against the reference loop with a reference step and a
//! force, the push-pull axis levitating, and a `kill -9` of each child in
//! real time that the supervisor answers with a restart and the rig with a
//! return to operation.

use maglev_tests::{
    assert_nothing_left, bin_dir, children_of, pid_of, read_events, read_recording, run_ok,
    scratch, supervisor, unique_name, wait_exit, wait_for, window,
};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::Duration;

/// `supervisor run --name NAME ARGS…` in the background.
fn start(name: &str, args: &[&str]) -> Child {
    Command::new(bin_dir().join("supervisor"))
        .args(["run", "--name", name])
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start supervisor")
}

fn ctl(name: &str, words: &[&str]) -> std::process::Output {
    let mut args = vec!["ctl", "--name", name];
    args.extend_from_slice(words);
    supervisor(&args)
}

/// The bytes of rig `R`'s recording of `rows`, as `supervisor run
/// --record` writes it.
fn csv_of<R: maglev::rigs::Rig>(rows: &[Vec<f64>]) -> Vec<u8> {
    let mut text = R::COLUMNS.join(",");
    text.push('\n');
    for r in rows {
        maglev::record::write_csv(r, &mut text);
    }
    text.into_bytes()
}

/// The four processes in lock-step reproduce the one-process reference
/// loop (`maglev::rigs::reference`) bit for bit, for every rig: the loops
/// exist once, and so does their order.
#[test]
fn every_rig_in_lockstep_equals_the_in_process_reference() {
    let _beside = maglev_tests::beside();
    use maglev::rigs::{reference, ControllerChoice, Drive, Rig};
    use maglev::spec::{Dimension, Profile};
    let dir = scratch("reference");
    let recorded = |rig: &str, seconds: &str, extra: &[&str]| -> Vec<u8> {
        let csv = dir.join(format!("{rig}.csv"));
        let mut args = vec![
            "--rig",
            rig,
            "--clock",
            "lockstep",
            "--duration",
            seconds,
            "--seed",
            "5",
            "--record",
            csv.to_str().expect("utf-8"),
        ];
        args.extend_from_slice(extra);
        run_ok(&unique_name(&format!("ref{}", &rig[..3])), &args);
        std::fs::read(&csv).expect("recording")
    };
    let none = ControllerChoice::default();
    // The suspension, with a reference step and a force.
    let rig = maglev::rigs::suspension::SuspensionRig::load("suspension").expect("rig");
    let xr = Profile::parse("step:6mm:5.5mm@0.3s", Dimension::Length).expect("spec");
    let f = Profile::parse("sine:0N:1N:3Hz", Dimension::Force).expect("spec");
    let drive = |k: u64| {
        let t = k as f64 * rig.period_s();
        Drive {
            tick: k,
            reference_m: xr.at(t),
            force_n: f.at(t),
            ..Drive::default()
        }
    };
    let rows = reference::run(&rig, &none, Some(5), drive, 3000).expect("reference");
    let procs = recorded(
        "suspension",
        "0.6",
        &[
            "--reference",
            "step:6mm:5.5mm@0.3s",
            "--force",
            "sine:0N:1N:3Hz",
        ],
    );
    assert!(
        procs == csv_of::<maglev::rigs::suspension::SuspensionRig>(&rows),
        "suspension"
    );
    // The push-pull axis with its rig file's PD gains.
    let rig = maglev::rigs::pushpull::PushPullRig::built_in().expect("rig");
    let drive = |k: u64| Drive {
        tick: k,
        ..rig.initial_drive()
    };
    let rows = reference::run(&rig, &none, Some(5), drive, 2500).expect("reference");
    assert!(
        recorded("pushpull", "0.5", &[]) == csv_of::<maglev::rigs::pushpull::PushPullRig>(&rows),
        "pushpull"
    );
    // The bearing with K_LSDP, through its load step at 0.5 s.
    let rig = maglev::rigs::bearing::BearingRig::built_in().expect("rig");
    let drive = |k: u64| Drive {
        tick: k,
        ..rig.initial_drive()
    };
    let rows = reference::run(&rig, &none, None, drive, 3500).expect("reference");
    assert!(
        recorded("bearing", "0.7", &[]) == csv_of::<maglev::rigs::bearing::BearingRig>(&rows),
        "bearing"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// The push-pull axis as four processes in lock-step, with the PD gains
/// of its rig file: two runs give the same bytes, the rotor lifts off its
/// touch-down bearing and settles clear of both.
#[test]
fn pushpull_runs_in_lockstep_reproducibly_and_levitates() {
    let _beside = maglev_tests::beside();
    let dir = scratch("pp-lockstep");
    let mut files = vec![];
    for n in 0..2 {
        let csv = dir.join(format!("p{n}.csv"));
        run_ok(
            &unique_name(&format!("ppl{n}")),
            &[
                "--rig",
                "pushpull",
                "--clock",
                "lockstep",
                "--duration",
                "2",
                "--record",
                csv.to_str().expect("utf-8"),
            ],
        );
        files.push(std::fs::read(&csv).expect("recording"));
    }
    assert!(files[0] == files[1], "two lock-step runs differ");
    let rec = read_recording(&dir.join("p0.csv"));
    assert_eq!(
        rec.columns,
        [
            "t_s",
            "x_m",
            "velocity_m_s",
            "current_p_a",
            "current_n_a",
            "force_n",
            "x_meas_m",
            "command_p_a",
            "command_n_a",
            "bias_p_a",
            "reference_m",
            "amp_safe"
        ]
    );
    let x = maglev_tests::column(&rec, "x_m");
    let safe = maglev_tests::column(&rec, "amp_safe");
    assert_eq!(x.len(), 10_000);
    // It starts on a touch-down bearing (±0.12 mm) ...
    assert!((x[0].abs() - 0.12e-3).abs() < 1e-9, "x0 {}", x[0]);
    // ... and holds still, clear of both, over the last 0.5 s.
    let last = &x[7500..];
    let (lo, hi) = last
        .iter()
        .fold((f64::MAX, f64::MIN), |(l, h), v| (l.min(*v), h.max(*v)));
    assert!(lo > -0.06e-3 && hi < 0.06e-3, "x in [{lo}, {hi}]");
    assert!(hi - lo < 2e-6, "still moving: {lo}..{hi}");
    assert!(safe[7500..].iter().all(|s| *s == 0.0));
    let _ = std::fs::remove_dir_all(&dir);
}

/// The time of the stack's latest recorded row (`t_s` of `ctl status`):
/// the rig's own time, which for the bearing falls behind the run's wall
/// time by every host stall the plant lets it stand still through.
fn rig_time(name: &str) -> Option<f64> {
    maglev_tests::status_value(name, "t_s")
}

/// Waits until the stack has recorded rows up to rig time `t_s`.
fn wait_rig_time(name: &str, t_s: f64) {
    assert!(
        maglev_tests::wait_rig_time(name, t_s, Duration::from_secs(120)),
        "{name}: the recording did not reach {t_s} s"
    );
}

/// The run times of the "recovered" events of `victim` in the
/// supervisor's log lines ("supervisor:    1.234 s  sensor-proc: recovered: …").
fn recoveries(lines: &[String], victim: &str) -> Vec<f64> {
    let what = format!("{victim}: recovered");
    lines
        .iter()
        .filter(|l| l.contains(&what))
        .filter_map(|l| {
            l.split(" s ")
                .next()?
                .split_whitespace()
                .last()?
                .parse()
                .ok()
        })
        .collect()
}

/// Run time from a victim's recovery to the next kill (or the end): the
/// checks below look at 0.8..1.2 s after it.
const SETTLE_S: f64 = 1.5;

/// One kill of [`kill_each`] in the recording's time: the rig time of
/// the latest row before the kill, and of the latest row once the
/// supervisor had said the victim recovered.
struct Kill {
    killed_s: f64,
    recovered_s: f64,
}

/// A real-time run of `rig` with a recording; each of `victims` is
/// `kill -9`ed in turn, the first at `first_kill_s` of rig time, each
/// next one once the previous has recovered and the recording has gone
/// `settle_s` of rig time past it. It follows the stack's own recording
/// and events, not the wall clock, so a loaded host that starts, restarts
/// or runs slowly changes nothing. Returns the recording, the events
/// (t_s, process, what) and the kills, one per victim in order.
fn kill_each(
    tag: &str,
    dir: &Path,
    rig: &str,
    first_kill_s: f64,
    settle_s: f64,
    victims: &[&str],
) -> (
    maglev::record::Recording,
    Vec<(f64, String, String)>,
    Vec<Kill>,
) {
    let name = unique_name(tag);
    let csv = dir.join("run.csv");
    let mut sup = start(
        &name,
        &["--rig", rig, "--record", csv.to_str().expect("utf-8")],
    );
    let lines = std::sync::Arc::new(std::sync::Mutex::new(Vec::<String>::new()));
    let reader = {
        let lines = lines.clone();
        let err = sup.stderr.take().expect("stderr");
        std::thread::spawn(move || {
            use std::io::BufRead;
            for l in std::io::BufReader::new(err).lines().map_while(Result::ok) {
                lines.lock().unwrap_or_else(|e| e.into_inner()).push(l);
            }
        })
    };
    let log = || lines.lock().unwrap_or_else(|e| e.into_inner()).clone();
    assert!(
        wait_for(|| children_of(&name).len() == 3, Duration::from_secs(30)),
        "{rig}: children did not start"
    );
    wait_rig_time(&name, first_kill_s);
    let mut kills = Vec::new();
    for victim in victims {
        let recovered_before = recoveries(&log(), victim).len();
        let before = pid_of(&name, victim);
        let killed_s = rig_time(&name).expect("the stack answers status");
        // SAFETY: SIGKILL to a process of this test's own stack.
        unsafe { libc::kill(before as libc::pid_t, libc::SIGKILL) };
        assert!(
            wait_for(
                || recoveries(&log(), victim).len() > recovered_before,
                Duration::from_secs(60)
            ),
            "{rig}: {victim} did not recover: {:?}",
            log()
        );
        let recovered_s = rig_time(&name).expect("the stack answers status");
        wait_rig_time(&name, recovered_s + settle_s);
        kills.push(Kill {
            killed_s,
            recovered_s,
        });
    }
    let stop = ctl(&name, &["stop"]);
    assert!(stop.status.success(), "{rig}: ctl stop: {stop:?}");
    let status = wait_exit(&mut sup, Duration::from_secs(60));
    reader.join().expect("stderr reader");
    assert!(status.success(), "{rig}: {}", log().join("\n"));
    assert!(
        children_of(&name).is_empty(),
        "children outlived the supervisor"
    );
    assert_nothing_left(&name);
    let events = read_events(&csv);
    (read_recording(&csv), events, kills)
}

/// The events say `victim` exited, was restarted and recovered, in that
/// order.
fn assert_restarted(events: &[(f64, String, String)], victim: &str) {
    let exited = events
        .iter()
        .find(|e| e.1 == victim && e.2.starts_with("exited"))
        .unwrap_or_else(|| panic!("no exit of {victim}: {events:?}"));
    let after = |what: &str, t: f64| {
        events
            .iter()
            .find(|e| e.1 == victim && e.2.starts_with(what) && e.0 >= t)
            .unwrap_or_else(|| panic!("{victim} not {what}: {events:?}"))
            .0
    };
    let restarting = after("restarting", exited.0);
    after("recovered", restarting);
}

/// Largest |value| of `column` over rows with t in [a, b).
fn peak(rec: &maglev::record::Recording, column: &str, a: f64, b: f64) -> f64 {
    window(rec, column, a, b)
        .into_iter()
        .fold(0.0, |m, v| m.max(v.abs()))
}

/// Mean of `column` over rows with t in [a, b).
fn mean(rec: &maglev::record::Recording, column: &str, a: f64, b: f64) -> f64 {
    let w = window(rec, column, a, b);
    w.iter().sum::<f64>() / w.len() as f64
}

/// The push-pull axis in real time: each child killed once, each
/// restarted, and the rotor back in the air, clear of its touch-down
/// bearings and with the coils on, 0.8 s after each recovery.
#[test]
fn kill_9_of_each_pushpull_child_restarts_and_relevitates() {
    let _alone = maglev_tests::alone();
    let victims = ["control-proc", "sensor-proc", "plant-proc"];
    let dir = scratch("k9pp");
    let (rec, events, kills) = kill_each("k9pp", &dir, "pushpull", 1.0, SETTLE_S, &victims);
    for (victim, kill) in victims.iter().zip(&kills) {
        assert_restarted(&events, victim);
        let t = kill.recovered_s;
        let x = peak(&rec, "x_m", t + 0.8, t + 1.2);
        assert!(
            x < 0.08e-3,
            "{victim}: |x| up to {x} m 0.8 s after its recovery"
        );
        // On, but for a tick or two a host stall may cost (the plant's
        // 2 ms watchdog).
        let off = mean(&rec, "amp_safe", t + 0.8, t + 1.2);
        assert!(
            off < 0.1,
            "{victim}: the coils are off {:.0} % of the time",
            off * 100.0
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// The bearing in real time under a 10 N step at the left end, which
/// K_LSDP holds within a micrometre: killing control-proc leaves the
/// amplifiers at their steady voltages and the rotor touches down; each
/// child killed once is restarted, and the restarted controller lifts
/// the rotor off its retainer bearing again.
#[test]
fn kill_9_of_each_bearing_child_restarts_and_lifts_the_rotor_again() {
    let _alone = maglev_tests::alone();
    let dir = scratch("k9b-rig");
    let rig = dir.join("bearing-10n.toml");
    let text = maglev::rigs::bearing::BUILT_IN_TEXT
        .replace("down_n = 30.0", "down_n = 10.0")
        .replace("at_s = 0.5", "at_s = 0.2");
    assert_ne!(text, maglev::rigs::bearing::BUILT_IN_TEXT);
    std::fs::write(&rig, text).expect("rig file");
    let victims = ["control-proc", "sensor-proc", "plant-proc"];
    let (rec, events, kills) = kill_each(
        "k9b",
        &dir,
        rig.to_str().expect("utf-8"),
        1.0,
        SETTLE_S,
        &victims,
    );
    let touchdowns = maglev_tests::column(&rec, "touchdowns");
    let t_s = maglev_tests::column(&rec, "t_s");
    assert_restarted(&events, "control-proc");
    // Rig time, which the rows carry: the events' run time runs ahead of
    // it by every host stall.
    let t_ctl = kills[0].killed_s;
    // Held before the fault (99 % of the rows) ... but where a host stall
    // kept the controller's answers away for more than the watchdog's
    // 2 ms: the amplifiers then fall back to their steady voltages (all
    // four deviations exactly 0, which no answer under the load gives),
    // and the rotor, unstable, strays some 8 µm over the next 30 ms before
    // the controller catches it. That is the rig's answer to a stall, not
    // a fault of the stack's; such stalls must stay rare.
    let e: Vec<&[f64]> = ["e_l1_v", "e_r1_v", "e_l3_v", "e_r3_v"]
        .iter()
        .map(|c| maglev_tests::column(&rec, c))
        .collect();
    let fallbacks: Vec<f64> = (0..t_s.len())
        .filter(|&i| e.iter().all(|c| c[i] == 0.0) && t_s[i] >= 0.5 && t_s[i] < t_ctl)
        .map(|i| t_s[i])
        .collect();
    let after_stall = |t: f64| fallbacks.iter().any(|w| t >= *w && t < w + 0.05);
    let g_l1 = maglev_tests::column(&rec, "g_l1_m");
    let before: Vec<(f64, f64)> = t_s
        .iter()
        .zip(g_l1)
        .filter(|(t, _)| **t >= 0.5 && **t < t_ctl)
        .map(|(t, g)| (*t, g.abs()))
        .collect();
    let mut g: Vec<f64> = before
        .iter()
        .filter(|(t, _)| !after_stall(*t))
        .map(|(_, g)| *g)
        .collect();
    assert!(
        g.len() * 2 > before.len(),
        "host stalls tripped the watchdog at {} of {} rows before the fault",
        fallbacks.len(),
        before.len()
    );
    g.sort_by(f64::total_cmp);
    let held = g[(g.len() * 99 / 100).min(g.len() - 1)];
    assert!(
        held < 5e-6,
        "not held before the fault: p99 |g_l1| {held} m, peak {} m, outside {} \
         watchdog fallbacks",
        g.last().copied().unwrap_or(f64::NAN),
        fallbacks.len()
    );
    // ... down on the retainer bearing after it ...
    let at = |t: f64| {
        t_s.iter()
            .position(|x| *x >= t)
            .map_or(*touchdowns.last().expect("rows"), |i| touchdowns[i])
    };
    assert!(
        at(t_ctl + 0.5) > at(t_ctl - 0.1),
        "the rotor did not touch down without its controller"
    );
    // ... and lifted again by the restarted controller.
    for (victim, kill) in victims.iter().zip(&kills) {
        assert_restarted(&events, victim);
        let t = kill.recovered_s;
        let g = peak(&rec, "g_l1_m", t + 0.8, t + 1.2);
        assert!(
            g < 5e-6,
            "{victim}: |g_l1| up to {g} m 0.8 s after its recovery"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}
