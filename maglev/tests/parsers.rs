//! Property tests of every parser a user's text reaches: quantities and
//! SPECs (`--reference`, `--force`), durations, and the rig files of each
//! kind. Random and mutated input never panics, and whatever is accepted
//! writes back to text that reads as the same values.

use maglev::rigs::registry::{AnyRig, BUILT_IN};
use maglev::spec::{
    check_seconds, duration_ticks, format_quantity, parse_quantity, show, Dimension, Profile,
};
use proptest::prelude::*;

const DIMS: [Dimension; 4] = [
    Dimension::Length,
    Dimension::Force,
    Dimension::Time,
    Dimension::Frequency,
];

fn dimension() -> impl Strategy<Value = Dimension> {
    prop::sample::select(DIMS.to_vec())
}

/// Numbers as a user might type them, special values included.
fn number_text() -> impl Strategy<Value = String> {
    prop_oneof![
        any::<f64>().prop_map(|v| format!("{v}")),
        any::<f64>().prop_map(|v| format!("{v:e}")),
        (-1000i64..1000).prop_map(|v| v.to_string()),
        (0.0f64..20.0).prop_map(|v| format!("{v:.3}")),
        prop::sample::select(vec![
            "", "-", "+", ".", "e5", "1e", "NaN", "inf", "-inf", "infinity", "1e309", "-0", "0x10",
            "1_000", " 6 ", "١",
        ])
        .prop_map(str::to_string),
    ]
}

fn unit_text() -> impl Strategy<Value = &'static str> {
    prop::sample::select(vec![
        "um", "µm", "mm", "cm", "m", "mN", "N", "kN", "ms", "us", "s", "Hz", "kHz", "", "M", "hz",
        "mmm", " mm",
    ])
}

/// One value of a SPEC: mostly a number with a unit, sometimes anything.
fn quantity_text() -> impl Strategy<Value = String> {
    prop_oneof![
        4 => (number_text(), unit_text()).prop_map(|(n, u)| format!("{n}{u}")),
        1 => ".{0,12}",
    ]
}

/// SPECs of every kind and shape, well formed or not.
fn spec_text() -> impl Strategy<Value = String> {
    let kind = prop::sample::select(vec!["const", "step", "square", "sine", "ramp", "", "CONST"]);
    let parts = prop::collection::vec(quantity_text(), 0..5);
    let at = prop::option::of(quantity_text());
    prop_oneof![
        4 => (kind, parts, at).prop_map(|(k, p, at)| {
            let mut s = format!("{k}:{}", p.join(":"));
            if let Some(t) = at {
                s = format!("{s}@{t}");
            }
            s
        }),
        1 => ".{0,40}",
    ]
}

/// `text` with one character inserted, removed or replaced at `at`.
fn mutate(text: &str, at: usize, op: u8, c: char) -> String {
    let mut chars: Vec<char> = text.chars().collect();
    let i = if chars.is_empty() {
        0
    } else {
        at % chars.len()
    };
    match op % 3 {
        0 => chars.insert(i, c),
        1 if !chars.is_empty() => {
            chars.remove(i);
        }
        _ if !chars.is_empty() => chars[i] = c,
        _ => chars.push(c),
    }
    chars.into_iter().collect()
}

/// Exercises what a run does with an accepted profile: none of it panics.
fn use_profile(p: &Profile) {
    let _ = p.range();
    let _ = p.check_within("x", 0.0002, 0.012, "mm", 1e-3);
    let _ = p.check_sampled("x", 5000.0);
    for t in [0.0, 0.1, 1e9, f64::MAX] {
        let _ = p.at(t);
    }
}

fn check_profile(text: &str, dim: Dimension) -> Result<(), TestCaseError> {
    if let Ok(p) = Profile::parse(text, dim) {
        use_profile(&p);
        let back = p.spec(dim);
        prop_assert_eq!(Profile::parse(&back, dim), Ok(p), "{} wrote {}", text, back);
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    #[test]
    fn quantities_read_back_as_written(text in quantity_text(), dim in dimension()) {
        if let Ok(v) = parse_quantity(&text, dim) {
            prop_assert!(v.is_finite(), "{} read as {}", text, v);
            let back = format_quantity(v, dim);
            prop_assert_eq!(parse_quantity(&back, dim), Ok(v), "{} wrote {}", text, back);
        }
    }

    #[test]
    fn every_finite_si_value_reads_back(v in any::<f64>(), dim in dimension()) {
        let text = format_quantity(v, dim);
        match parse_quantity(&text, dim) {
            Ok(back) => prop_assert_eq!(back, v),
            Err(_) => prop_assert!(!v.is_finite(), "{} refused", text),
        }
    }

    #[test]
    fn specs_never_panic_and_read_back(text in spec_text(), dim in dimension()) {
        check_profile(&text, dim)?;
    }

    #[test]
    fn mutated_specs_never_panic_and_read_back(
        base in prop::sample::select(vec![
            "const:6mm", "step:6mm:5.5mm@2s", "square:6mm:0.75mm:1Hz",
            "sine:6mm:0.1mm:2Hz", "step:0N:2.5N@2s", "sine:0N:1N:3kHz",
        ]),
        edits in prop::collection::vec((any::<usize>(), any::<u8>(), any::<char>()), 1..4),
        dim in dimension(),
    ) {
        let mut text = base.to_string();
        for (at, op, c) in edits {
            text = mutate(&text, at, op, c);
        }
        check_profile(&text, dim)?;
    }

    #[test]
    fn durations_never_panic_and_count_the_same_ticks(
        text in number_text(),
        period_ns in prop::sample::select(vec![1u64, 200_000, 1_000_000, 1_000_000_000]),
    ) {
        let Ok(seconds) = text.trim().parse::<f64>() else { return Ok(()) };
        let period_s = period_ns as f64 * 1e-9;
        let _ = check_seconds("--duration", seconds);
        if let Ok(n) = duration_ticks("--duration", seconds, period_s, period_ns) {
            prop_assert!(n >= 1 && n.checked_mul(period_ns).is_some());
            let back: f64 = show(seconds).parse().map_err(|e| TestCaseError::fail(format!("{e}")))?;
            prop_assert_eq!(duration_ticks("--duration", back, period_s, period_ns), Ok(n));
        }
    }

    #[test]
    fn any_duration_is_checked_without_panic(seconds in any::<f64>()) {
        if let Ok(d) = check_seconds("--duration", seconds) {
            prop_assert!(seconds > 0.0 && d.as_secs_f64() <= seconds * (1.0 + 1e-12) + 1e-9);
        }
    }
}

/// Values a rig file's key may be set to: numbers of every kind, and
/// other TOML types.
fn toml_value() -> impl Strategy<Value = String> {
    prop_oneof![
        4 => any::<f64>().prop_map(|v| if v.is_finite() { format!("{v:e}") } else { "nan".into() }),
        2 => (-1e3f64..1e3).prop_map(|v| format!("{v}")),
        2 => any::<i64>().prop_map(|v| v.to_string()),
        1 => (0i64..100).prop_map(|v| v.to_string()),
        1 => prop::sample::select(vec![
            "inf", "-inf", "nan", "true", "\"x\"", "[]", "[0, 1]", "[5, 9]", "[1.0, 2.0]",
            "\"chopper\"", "\"averaged\"", "\"coil\"", "\"differentiated\"", "\"bipolar\"",
            "\"linearised\"", "{}", "1e309", "0", "-0.0", "1e-300", "1e300",
        ])
        .prop_map(str::to_string),
    ]
}

/// The built-in text of rig `idx` with some of its `key = value` lines
/// given other values, or removed, or a line added.
fn mutated_rig() -> impl Strategy<Value = (usize, String)> {
    let edits = prop::collection::vec((any::<usize>(), 0u8..6, toml_value()), 1..4);
    (0..BUILT_IN.len(), edits).prop_map(|(idx, edits)| {
        let mut lines: Vec<String> = BUILT_IN[idx].1.lines().map(str::to_string).collect();
        for (at, op, value) in edits {
            let keyed: Vec<usize> = (0..lines.len())
                .filter(|&i| {
                    let l = lines[i].trim_start();
                    l.contains(" = ") && !l.starts_with('#')
                })
                .collect();
            if keyed.is_empty() {
                break;
            }
            let i = keyed[at % keyed.len()];
            let key = lines[i].split(" = ").next().unwrap_or("").to_string();
            match op {
                0 | 1 => lines[i] = format!("{key} = {value}"),
                // Near the old value, which the rig more often accepts.
                2 | 3 => lines[i] = nudged(&lines[i], &key, at),
                4 => {
                    lines.remove(i);
                }
                _ => lines.insert(i, format!("{key}x = {value}")),
            }
        }
        (idx, lines.join("\n"))
    })
}

/// `line` (`key = number  # comment`) with its number scaled by a factor
/// between 0.5 and 2 chosen by `seed`; other lines unchanged.
fn nudged(line: &str, key: &str, seed: usize) -> String {
    let value = line.split(" = ").nth(1).unwrap_or("");
    let value = value.split('#').next().unwrap_or("").trim();
    match value.parse::<f64>() {
        Ok(v) => {
            let factor = 0.5 + 1.5 * (seed % 1000) as f64 / 1000.0;
            format!("{key} = {:e}", v * factor)
        }
        Err(_) => line.to_string(),
    }
}

/// Parses `text` as a rig file of any kind; if it is accepted, writes it
/// as TOML and checks that it reads back equal.
fn check_rig(text: &str) -> Result<(), TestCaseError> {
    let Ok(rig) = AnyRig::parse(text, "t") else {
        return Ok(());
    };
    let toml = rig
        .to_toml()
        .map_err(|e| TestCaseError::fail(format!("{e}")))?;
    match AnyRig::parse(&toml, "t") {
        Ok(again) => prop_assert_eq!(&again, &rig, "{}", toml),
        Err(e) => prop_assert!(
            false,
            "the accepted rig wrote back as refused: {}\n{}",
            e,
            toml
        ),
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn mutated_rig_files_never_panic_and_read_back((_idx, text) in mutated_rig()) {
        check_rig(&text)?;
    }

    #[test]
    fn damaged_rig_files_never_panic(
        idx in 0..BUILT_IN.len(),
        edits in prop::collection::vec((any::<usize>(), any::<u8>(), any::<char>()), 1..8),
    ) {
        let mut text = BUILT_IN[idx].1.to_string();
        for (at, op, c) in edits {
            text = mutate(&text, at, op, c);
        }
        check_rig(&text)?;
    }

    #[test]
    fn random_text_is_no_rig_file(text in ".{0,200}") {
        check_rig(&text)?;
    }

    /// The sweep's way in: a number at any dotted path of a built-in rig.
    #[test]
    fn values_set_at_any_path_never_panic(
        idx in 0..BUILT_IN.len(),
        path in prop::sample::select(vec![
            "magnet.mass_kg", "magnet.nominal_gap_m", "amplifier.supply_v",
            "amplifier.max_output_v", "amplifier.min_output_v", "sensors.rate_hz",
            "controller.wn", "rotor.mass_kg", "rotor.static_force_n",
            "rotor.force_constant_n_m2_a2", "amplifier.max_current_a", "magnets.resistance_ohm",
            "spin.rpm", "sensors.seed", "realtime.priority", "rig.kind", "nope.x", "magnet",
            "", ".", "a..b",
        ]),
        value in any::<f64>(),
    ) {
        let loaded = AnyRig::load_with(BUILT_IN[idx].0, &[(path.to_string(), value)]);
        if let Ok(AnyRig::Suspension(r)) = &loaded {
            prop_assert!(maglev::rigs::suspension::model::Design::check(r, "t").is_ok());
        }
    }
}

/// Every number of every built-in rig nudged by 1 % in turn: most such
/// rigs are accepted, and each accepted one reads back equal.
#[test]
fn nudged_rigs_are_mostly_accepted_and_read_back() {
    for (name, text) in BUILT_IN {
        let lines: Vec<&str> = text.lines().collect();
        let (mut tried, mut accepted) = (0, 0);
        for i in 0..lines.len() {
            let l = lines[i].trim_start();
            if l.starts_with('#') || !l.contains(" = ") {
                continue;
            }
            let key = lines[i].split(" = ").next().unwrap_or("");
            let mut edited = lines.clone();
            let line = nudged(lines[i], key, 340);
            edited[i] = &line;
            let edited = edited.join("\n");
            tried += 1;
            let ok = AnyRig::parse(&edited, "t").is_ok();
            accepted += usize::from(ok);
            if let Err(e) = check_rig(&edited) {
                panic!("{name}, line {i}: {e}");
            }
        }
        assert!(
            2 * accepted > tried,
            "{name}: {accepted} of {tried} accepted"
        );
        check_rig(text).unwrap_or_else(|e| panic!("{name}: {e}"));
    }
}
