//! The bearing's controller files, in the format every rig reads
//! (`maglev::rigs::controller_file`): the file of `K_LSDP` reads back bit
//! for bit and passes every check, each kind of bad file is refused with a
//! message that names the problem, and the loop is checked at each of the
//! rig's spins.
//!
//! The bad files are the good one edited through `toml::Value` (TOML has
//! `nan` and `inf` literals, so a non-finite entry reaches the loader).

use maglev::rigs::bearing::controller_file::{self, HEADER};
use maglev::rigs::bearing::{design, k_lsdp, BearingRig, BUILT_IN_TEXT};
use maglev::rigs::controller_file::FileError;
use std::sync::OnceLock;

fn rig() -> BearingRig {
    BearingRig::built_in().unwrap()
}

/// The text `supervisor design --rig bearing --out` writes.
fn good_text() -> &'static str {
    static TEXT: OnceLock<String> = OnceLock::new();
    TEXT.get_or_init(|| {
        let r = rig();
        let d = k_lsdp(&r).unwrap();
        controller_file::lsdp_file(&d, &r, Some((0.0, d.margin)))
            .unwrap()
            .to_toml(HEADER)
    })
}

fn table() -> toml::Table {
    toml::from_str(good_text()).unwrap()
}

fn text_of(t: &toml::Table) -> String {
    toml::to_string(t).unwrap()
}

fn section<'a>(t: &'a mut toml::Table, name: &str) -> &'a mut toml::Table {
    t.get_mut(name)
        .and_then(|v| v.as_table_mut())
        .unwrap_or_else(|| panic!("no [{name}]"))
}

fn rows<'a>(t: &'a mut toml::Table, sec: &str, key: &str) -> &'a mut Vec<toml::Value> {
    section(t, sec)
        .get_mut(key)
        .and_then(|v| v.as_array_mut())
        .unwrap_or_else(|| panic!("no {sec}.{key}"))
}

fn row<'a>(t: &'a mut toml::Table, sec: &str, key: &str, r: usize) -> &'a mut Vec<toml::Value> {
    rows(t, sec, key)[r].as_array_mut().unwrap()
}

/// Checks an edited file against the built-in rig, expecting a refusal;
/// returns it and its message.
fn refused(t: &toml::Table) -> (FileError, String) {
    match controller_file::check(&text_of(t), "k.toml", &rig()) {
        Ok(_) => panic!("the edited file was accepted"),
        Err(e) => {
            let m = e.to_string();
            println!("refused: {m}");
            (e, m)
        }
    }
}

#[test]
fn the_k_lsdp_file_reads_back_bit_for_bit_and_passes_its_checks() {
    let r = rig();
    let d = k_lsdp(&r).unwrap();
    let want = design::tustin(&d.controller, 2e-4).unwrap();
    let file = maglev::rigs::controller_file::parse(good_text(), "k.toml").unwrap();
    let maglev::rigs::controller_file::Body::Linear(lin) = &file.body else {
        panic!("not a linear controller")
    };
    let (continuous, method) = lin.continuous.as_ref().expect("[continuous]");
    assert_eq!(
        continuous, &d.controller,
        "continuous part not bit-identical"
    );
    assert_eq!(method, "tustin");
    assert_eq!(file.provenance.design["gamma_vertical"], 7.0796);
    assert_eq!(file.provenance.design["gamma_horizontal"], 4.4222);
    assert_eq!(file.rig.kind, "bearing");
    let k = controller_file::check(good_text(), "k.toml", &r).unwrap();
    assert_eq!(
        controller_file::discrete_controller(&k).unwrap(),
        want,
        "discrete part not bit-identical"
    );
    // Checked at the built-in rig's one spin, 10000 rpm, with the stack's
    // delay.
    assert!(k.other_loops.is_empty());
    assert_eq!(k.sampled.eigenvalues.len(), 12 + 36 + 4);
    let rho = k.sampled.spectral_radius();
    assert!(rho > 0.99 && rho < 0.995, "spectral radius {rho}");
    // What runs computes what the design's discretisation does.
    let mut a = maglev::rigs::controller_file::LinearLaw::new(&k);
    let mut b = maglev::rigs::bearing::ControllerRunner::new(&want);
    for i in 0..50 {
        let y = [1e-6 * (i as f64).sin(), 2e-7, -3e-7, 1e-7];
        let u = a.step(&y, f64::NAN).expect("finite");
        assert_eq!(u, &b.step(y)[..]);
    }
}

#[test]
fn unknown_fields_are_refused_by_name() {
    for (sec, key) in [
        (None, "comment"),
        (Some("provenance"), "gamma_diagonal"),
        (Some("discrete"), "prewarp_hz"),
        (Some("signals"), "sign"),
        (Some("rig"), "spin_rpm"),
    ] {
        let mut t = table();
        let target = match sec {
            None => &mut t,
            Some(s) => section(&mut t, s),
        };
        target.insert(key.to_string(), toml::Value::Integer(1));
        let (e, m) = refused(&t);
        assert!(matches!(e, FileError::Parse { .. }), "{m}");
        assert!(m.contains("unknown field") && m.contains(key), "{key}: {m}");
    }
    let mut t = table();
    section(&mut t, "signals").remove("outputs");
    let (_, m) = refused(&t);
    assert!(m.contains("missing field") && m.contains("outputs"), "{m}");
}

#[test]
fn inconsistent_shapes_are_refused_naming_the_matrix() {
    // A ragged row.
    let mut t = table();
    row(&mut t, "discrete", "a", 7).pop();
    let (e, m) = refused(&t);
    assert!(
        matches!(&e, FileError::Ragged { matrix, row: 7, len: 35, expected: 36, .. } if matrix == "discrete.a"),
        "{m}"
    );
    assert!(m.contains("row 7 of discrete.a has 35 entries"), "{m}");
    // Not square: a row missing from A alone.
    let mut t = table();
    rows(&mut t, "continuous", "a").pop();
    let (e, m) = refused(&t);
    assert!(
        matches!(&e, FileError::Shape { matrix, rows: 35, cols: 36, .. } if matrix == "continuous.a"),
        "{m}"
    );
    // B with a row too many for A.
    let mut t = table();
    let extra = rows(&mut t, "discrete", "b")[0].clone();
    rows(&mut t, "discrete", "b").push(extra);
    let (e, m) = refused(&t);
    assert!(
        matches!(&e, FileError::Shape { matrix, rows: 37, cols: 4, .. } if matrix == "discrete.b"),
        "{m}"
    );
}

#[test]
fn a_controller_without_every_command_or_with_a_signal_of_another_rig_is_refused() {
    // 3 outputs: a row of C and of D gone, and e_r3_v no longer named.
    let mut t = table();
    for part in ["continuous", "discrete"] {
        rows(&mut t, part, "c").pop();
        rows(&mut t, part, "d").pop();
    }
    for key in ["outputs", "output_units", "output_operating"] {
        section(&mut t, "signals")
            .get_mut(key)
            .and_then(|v| v.as_array_mut())
            .unwrap()
            .pop();
    }
    let (e, m) = refused(&t);
    assert!(matches!(e, FileError::Invalid { .. }), "{m}");
    assert!(
        m.contains("signals.outputs") && m.contains("e_r3_v is named 0 times"),
        "{m}"
    );
    // Names as the former format wrote them are not the rig's.
    let mut t = table();
    section(&mut t, "signals").insert(
        "inputs".into(),
        toml::Value::Array(
            ["g_l1", "g_r1", "g_l3", "g_r3"]
                .iter()
                .map(|s| toml::Value::String(s.to_string()))
                .collect(),
        ),
    );
    let (_, m) = refused(&t);
    assert!(
        m.contains("signals.inputs[0] = \"g_l1\"") && m.contains("g_l1_m, g_r1_m, g_l3_m, g_r3_m"),
        "{m}"
    );
    // A unit other than the signal's.
    let mut t = table();
    let units = section(&mut t, "signals")
        .get_mut("input_units")
        .and_then(|v| v.as_array_mut())
        .unwrap();
    units[2] = toml::Value::String("mm".into());
    let (_, m) = refused(&t);
    assert!(
        m.contains("signals.input_units[2] = \"mm\"") && m.contains("\"m\""),
        "{m}"
    );
}

#[test]
fn nan_and_infinite_entries_are_refused_by_position() {
    for (sec, key, r, c, v, shown) in [
        ("discrete", "a", 3, 5, f64::NAN, "NaN"),
        ("continuous", "b", 10, 2, f64::INFINITY, "inf"),
        ("discrete", "d", 0, 0, f64::NEG_INFINITY, "-inf"),
    ] {
        let mut t = table();
        row(&mut t, sec, key, r)[c] = toml::Value::Float(v);
        let text = text_of(&t);
        assert!(
            text.contains("nan") || text.contains("inf"),
            "TOML literal written"
        );
        let e = controller_file::check(&text, "k.toml", &rig()).unwrap_err();
        let m = e.to_string();
        let name = format!("{sec}.{key}");
        assert!(
            matches!(&e, FileError::NotFinite { matrix, row, col, .. }
                if *matrix == name && *row == r && *col == c),
            "{m}"
        );
        assert!(
            m.contains(&format!("{name}[{r}][{c}] = {shown}")) && m.contains("not a finite number"),
            "{m}"
        );
    }
}

#[test]
fn an_unstable_closed_loop_is_refused_naming_the_eigenvalue() {
    // The same controller with negative feedback (u = −K y), declared as
    // designed discrete so that only the stability check can catch it.
    let mut t = table();
    t.remove("continuous");
    section(&mut t, "discrete").insert("method".into(), toml::Value::String("direct".into()));
    for key in ["c", "d"] {
        for r in rows(&mut t, "discrete", key).iter_mut() {
            for v in r.as_array_mut().unwrap() {
                let x = v.as_float().or(v.as_integer().map(|i| i as f64)).unwrap();
                *v = toml::Value::Float(-x);
            }
        }
    }
    let (e, m) = refused(&t);
    let FileError::Unstable(u) = e else {
        panic!("not refused as unstable: {m}")
    };
    assert_eq!(
        u.condition.as_deref(),
        Some("at 10000 rpm"),
        "the rig's spin"
    );
    assert!(
        u.modulus > 1.0 && (u.re.hypot(u.im) - u.modulus).abs() < 1e-12,
        "{m}"
    );
    assert!(u.unstable >= 1 && u.total == 52, "{m}");
    assert!(
        m.contains("at 10000 rpm")
            && m.contains("is unstable: eigenvalue z = ")
            && m.contains("one-step delay"),
        "{m}"
    );
}

#[test]
fn the_spin_of_the_rig_it_is_checked_against_decides_stability() {
    // K_LSDP's sampled loop loses stability as the spin grows (spectral
    // radius 0.9912 at 0 rpm, 0.9945 at 20000 rpm): a rig spinning far
    // beyond refuses the same file.
    let radius = |rpm: f64| {
        let text = BUILT_IN_TEXT.replace("rpm = 10000.0 ", &format!("rpm = {rpm:.1} "));
        let r = BearingRig::parse(&text, "t").unwrap();
        match controller_file::check(good_text(), "k.toml", &r) {
            Ok(k) => (k.sampled.spectral_radius(), None),
            Err(e) => (f64::NAN, Some(e.to_string())),
        }
    };
    let (r0, e0) = radius(0.0);
    let (r20, e20) = radius(20000.0);
    assert!(e0.is_none() && e20.is_none(), "{e0:?} {e20:?}");
    assert!(r0 < r20 && r20 < 1.0, "{r0} {r20}");
    let (_, e) = radius(100000.0);
    let m = e.expect("100000 rpm accepted");
    assert!(m.contains("at 100000 rpm") && m.contains("unstable"), "{m}");
    // A spin profile is checked at each of its points: the interface
    // carries the plant at each, and the first one that fails is named.
    let text = BUILT_IN_TEXT.replace(
        "rpm = 10000.0 ",
        "profile = [[0.0, 10000.0], [0.5, 0.0], [1.0, 100000.0]] ",
    );
    let r = BearingRig::parse(&text, "t").unwrap();
    use maglev::rigs::interface::RigInterface;
    let conditions: Vec<Option<String>> = r
        .controller_interface()
        .also_checked_at
        .iter()
        .map(|p| p.condition.clone())
        .collect();
    assert_eq!(
        conditions,
        [Some("at 10000 rpm".into()), Some("at 100000 rpm".into())]
    );
    let m = controller_file::check(good_text(), "k.toml", &r)
        .unwrap_err()
        .to_string();
    assert!(m.contains("at 100000 rpm"), "{m}");
    // Without the unstable point, every spin's loop is reported.
    let text = BUILT_IN_TEXT.replace(
        "rpm = 10000.0 ",
        "profile = [[0.0, 10000.0], [0.5, 0.0], [1.0, 20000.0]] ",
    );
    let r = BearingRig::parse(&text, "t").unwrap();
    let k = controller_file::check(good_text(), "k.toml", &r).unwrap();
    assert_eq!(k.other_loops.len(), 2);
    assert!(k.other_loops.iter().all(|l| l.is_stable()));
}

#[test]
fn rate_version_and_a_discrete_part_not_its_methods_are_refused() {
    // The rig the file is checked against controls at another rate.
    let text = BUILT_IN_TEXT.replace("control_rate_hz = 5000.0", "control_rate_hz = 10000.0");
    let r = BearingRig::parse(&text, "t").unwrap();
    let m = controller_file::check(good_text(), "k.toml", &r)
        .unwrap_err()
        .to_string();
    assert!(
        m.contains("rig.control_rate_hz = 5000") && m.contains("10000"),
        "{m}"
    );
    let mut t = table();
    t.insert("version".into(), toml::Value::Integer(2));
    let (_, m) = refused(&t);
    assert!(m.contains("version = 2") && m.contains("version 1"), "{m}");
    let mut t = table();
    let v = row(&mut t, "discrete", "a", 0)[0].as_float().unwrap();
    row(&mut t, "discrete", "a", 0)[0] = toml::Value::Float(v * (1.0 + 1e-4));
    let (e, m) = refused(&t);
    assert!(matches!(e, FileError::Inconsistent { .. }), "{m}");
    assert!(m.contains("not the tustin transform"), "{m}");
}

#[test]
fn a_missing_file_a_file_for_another_kind_and_the_former_format_are_refused() {
    let e = controller_file::load_for_rig("/nonexistent/k.toml", &rig()).unwrap_err();
    let m = e.to_string();
    assert!(matches!(e, FileError::Read { .. }), "{m}");
    assert!(m.contains("/nonexistent/k.toml"), "{m}");
    let mut t = table();
    section(&mut t, "rig").insert("kind".into(), toml::Value::String("suspension".into()));
    let (_, m) = refused(&t);
    assert!(
        m.contains("rig.kind = \"suspension\"") && m.contains("another kind of rig"),
        "{m}"
    );
    let mut t = table();
    t.insert(
        "format".into(),
        toml::Value::String(controller_file::FORMER_FORMAT.into()),
    );
    let (_, m) = refused(&t);
    assert!(
        m.contains("maglev-bearing-controller")
            && m.contains("maglev-controller")
            && m.contains("supervisor design --rig bearing --out FILE"),
        "{m}"
    );
    let m = controller_file::check("format = 3\n", "k.toml", &rig())
        .unwrap_err()
        .to_string();
    assert!(
        m.contains("k.toml") && m.contains("linear controller file"),
        "{m}"
    );
}
