//! Property tests of the supervisor's parsers of command-line values:
//! `--cores`, `--set`, `--rt`, `--name` and the words of `ctl`. Random and
//! mutated input never panics, and whatever is accepted writes back to
//! text that reads as the same values.

use maglev_bus::{RtMode, StackName};
use maglev_stack::ctl;
use maglev_stack::placement::parse_cores;
use proptest::prelude::*;
use supervisor::sweep::Axis;

fn number_text() -> impl Strategy<Value = String> {
    prop_oneof![
        any::<f64>().prop_map(|v| format!("{v}")),
        any::<f64>().prop_map(|v| format!("{v:e}")),
        (-5i64..300).prop_map(|v| v.to_string()),
        prop::sample::select(vec!["", "-", "NaN", "inf", "1e309", "x3", "..", "1.", "-0"])
            .prop_map(str::to_string),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    #[test]
    fn cores_read_back(parts in prop::collection::vec(number_text(), 0..4), junk in ".{0,8}") {
        for text in [parts.join(","), junk] {
            if let Ok(cores) = parse_cores(&text) {
                let back: Vec<String> = cores.iter().map(usize::to_string).collect();
                prop_assert_eq!(parse_cores(&back.join(",")).ok(), Some(cores));
            }
        }
    }

    #[test]
    fn sweep_axes_read_back(
        path in prop::sample::select(vec!["magnet.mass_kg", "a", "a.b.c", "", "a..b", "a b", "x.", "é"]),
        values in prop::collection::vec(number_text(), 1..4),
        range in any::<bool>(),
        points in prop::option::of(number_text()),
        junk in ".{0,30}",
    ) {
        let spec = if range && values.len() >= 2 {
            let mut s = format!("{}..{}", values[0], values[1]);
            if let Some(p) = points {
                s = format!("{s}x{p}");
            }
            s
        } else {
            values.join(",")
        };
        for text in [format!("{path}={spec}"), junk] {
            if let Ok(axis) = Axis::parse(&text) {
                let back = axis.spec();
                prop_assert_eq!(Axis::parse(&back).ok(), Some(axis), "{} wrote {}", text, back);
            }
        }
    }

    #[test]
    fn ctl_words_read_back(
        verb in prop::sample::select(vec!["status", "stop", "setpoint", "force", "restart", "--json", "jump", ""]),
        args in prop::collection::vec(
            prop_oneof![
                number_text().prop_map(|n| format!("{n}mm")),
                number_text().prop_map(|n| format!("{n}N")),
                prop::sample::select(vec!["--json", "plant-proc", "control-proc", "sensor", "status"])
                    .prop_map(str::to_string),
                ".{0,6}",
            ],
            0..3,
        ),
    ) {
        let mut words = vec![verb.to_string()];
        words.extend(args);
        if let Ok(req) = ctl::parse(&words) {
            let back = ctl::words(&req);
            prop_assert!(back.is_some(), "{:?} has no words", req);
            let back = back.unwrap_or_default();
            prop_assert_eq!(ctl::parse(&back).ok(), Some(req), "{:?} wrote {:?}", words, back);
        }
    }

    #[test]
    fn rt_modes_and_stack_names_read_back(text in ".{0,30}") {
        if let Ok(m) = text.parse::<RtMode>() {
            prop_assert_eq!(m.to_string().parse::<RtMode>().ok(), Some(m));
        }
        if let Ok(name) = StackName::new(&text) {
            prop_assert!(!text.starts_with('-'));
            prop_assert_eq!(StackName::new(name.as_str()).ok(), Some(name));
        }
    }
}
