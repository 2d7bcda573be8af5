//! The bearing's touch-down guard (`maglev::rigs::bearing::touchdown`) in
//! closed loop with the rotor, in the order the stack runs every tick
//! (`maglev::rigs::reference`, the sim clock's and lock-step's loop): the
//! built-in `K_LSDP` behind the guard, a constant step at the left end
//! from 0.5 s, 10000 rpm.
//!
//! Without the guard, `K_LSDP` throws the rotor from one retainer bearing
//! to the other under 70 N and more, for as long as the load stays
//! (`bearing_lsdp.rs`). With it, every step from 0 to 150 N ends its
//! touch-downs within 1 s, and none follow in the 3 s after: up to 60 N
//! the rotor is lifted again and held off the stops, from 70 N it rests on
//! them.

use maglev::rigs::bearing::touchdown::{GuardMode, LIFT_S, RETRY_S, SETTLE_S};
use maglev::rigs::bearing::{BearingRig, BUILT_IN_TEXT, DEFAULT_LIFT_LIMIT_N};
use maglev::rigs::reference::InProcess;
use maglev::rigs::{ControllerChoice, Drive, Rig};

const STEP_AT_S: f64 = 0.5;
const RUN_S: f64 = 4.5;

/// The built-in rig with its 30 N step at the left end replaced.
fn rig_with_step(down_n: f64, lateral_n: f64) -> BearingRig {
    let text = BUILT_IN_TEXT
        .replace("down_n = 30.0", &format!("down_n = {down_n:.1}"))
        .replace("lateral_n = 0.0", &format!("lateral_n = {lateral_n:.1}"));
    assert!(text.contains(&format!("down_n = {down_n:.1}")));
    BearingRig::parse(&text, "test rig").expect("the rig file parses")
}

/// What a run showed.
struct Run {
    /// Times of the ticks at which the touch-down count rose.
    touchdowns_at: Vec<f64>,
    /// Ticks of the last second with an axis at its stop.
    on_stop_late: usize,
    /// Largest |gap| of the last second, m.
    peak_late: f64,
    mode: GuardMode,
    landings: u64,
    lifts: u64,
}

fn run(rig: &BearingRig, seconds: f64) -> Run {
    let mut lp = InProcess::new(rig, &ControllerChoice::default(), None).expect("controller");
    let c = rig.touchdown.clearance_m;
    let dt = rig.period_s();
    let ticks = (seconds / dt).round() as u64;
    let mut last = 0;
    let mut out = Run {
        touchdowns_at: Vec::new(),
        on_stop_late: 0,
        peak_late: 0.0,
        mode: GuardMode::Levitating,
        landings: 0,
        lifts: 0,
    };
    for k in 0..ticks {
        let t = k as f64 * dt;
        let s = lp.tick(&Drive {
            tick: k,
            ..rig.initial_drive()
        });
        if s.state.touchdowns > last {
            out.touchdowns_at.push(t);
            last = s.state.touchdowns;
        }
        if t >= seconds - 1.0 {
            let worst = s.state.gaps_m.iter().fold(0.0f64, |w, g| w.max(g.abs()));
            out.peak_late = out.peak_late.max(worst);
            out.on_stop_late += usize::from(worst >= c * (1.0 - 1e-9));
        }
    }
    let guard = lp.controller().guard();
    out.mode = guard.mode();
    out.landings = guard.landings();
    out.lifts = guard.lifts();
    out
}

#[test]
fn every_step_to_150_n_ends_its_touchdowns_within_a_second() {
    // The lift limit the rig file defaults to lies between what the guard
    // lifts (60 N) and what defeats the lift (70 N).
    const { assert!(DEFAULT_LIFT_LIMIT_N > 60.0 && DEFAULT_LIFT_LIMIT_N < 70.0) };
    // The first retry comes after the window this test watches.
    const { assert!(STEP_AT_S + SETTLE_S + LIFT_S + RETRY_S > RUN_S) };
    let mut table = String::new();
    for step in (0..=15).map(|i| f64::from(i) * 10.0) {
        let r = run(&rig_with_step(step, 0.0), RUN_S);
        let last = r.touchdowns_at.last().copied();
        table.push_str(&format!(
            "{step:5.0} N: {} touch-downs, the last at {last:?} s, {} landings, {} lifts, \
             {:?}, peak of the last second {:.1} µm\n",
            r.touchdowns_at.len(),
            r.landings,
            r.lifts,
            r.mode,
            r.peak_late * 1e6
        ));
        if let Some(t) = last {
            assert!(
                t < STEP_AT_S + 1.0,
                "{step} N: a touch-down at {t} s, more than 1 s after the step\n{table}"
            );
        }
        if step <= 60.0 {
            // Held, or lifted again: off the stops, centred.
            assert_eq!(r.mode, GuardMode::Levitating, "{step} N\n{table}");
            assert_eq!(r.on_stop_late, 0, "{step} N\n{table}");
            assert!(r.peak_late < 5e-6, "{step} N\n{table}");
            assert_eq!(r.lifts, r.landings, "{step} N\n{table}");
        } else {
            // Resting on the stops, by the guard's decision.
            assert!(
                matches!(r.mode, GuardMode::Resting { .. }),
                "{step} N\n{table}"
            );
            assert_eq!(r.lifts, 0, "{step} N\n{table}");
        }
        // A load it cannot hold cycled without the guard; a step it rides
        // out has none.
        if step <= 30.0 {
            assert!(r.touchdowns_at.is_empty(), "{step} N\n{table}");
        }
    }
    println!("{table}");
}

#[test]
fn a_lateral_or_an_upward_load_ends_its_touchdowns_within_a_second_too() {
    for (down, lateral) in [(0.0, 100.0), (0.0, -150.0), (-100.0, 0.0), (100.0, 100.0)] {
        let r = run(&rig_with_step(down, lateral), RUN_S);
        let what = format!(
            "{down} N down, {lateral} N lateral: touch-downs at {:?}, {:?}",
            r.touchdowns_at, r.mode
        );
        assert!(!r.touchdowns_at.is_empty(), "{what}");
        assert!(
            r.touchdowns_at.iter().all(|t| *t < STEP_AT_S + 1.0),
            "{what}"
        );
        assert!(r.landings >= 1, "{what}");
        println!("{what}");
    }
}

#[test]
fn a_load_that_goes_away_is_carried_again() {
    let text = BUILT_IN_TEXT
        .replace("down_n = 30.0", "down_n = 100.0")
        .replace("# until_s = 1.0", "until_s = 2.0");
    assert!(text.contains("\nuntil_s = 2.0"));
    let rig = BearingRig::parse(&text, "test rig").expect("the rig file parses");
    let r = run(&rig, 8.0);
    let what = format!(
        "touch-downs at {:?}, {:?}, {} landings, {} lifts, peak of the last second {} m",
        r.touchdowns_at, r.mode, r.landings, r.lifts, r.peak_late
    );
    println!("{what}");
    // It rested while the load stayed: no lift before the retry ...
    assert!(
        r.touchdowns_at.iter().all(|t| *t < STEP_AT_S + 1.0),
        "{what}"
    );
    // ... which lifted it once the load had gone, and it is held.
    assert_eq!(r.mode, GuardMode::Levitating, "{what}");
    assert_eq!(r.lifts, 1, "{what}");
    assert_eq!(r.on_stop_late, 0, "{what}");
    assert!(r.peak_late < 5e-6, "{what}");
}
