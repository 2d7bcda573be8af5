//! Bearing controller files (`maglev::rigs::bearing::controller_file`): the file
//! of `K_LSDP` reads back bit for bit and passes every check, and each kind
//! of bad file is refused with a message that names the problem.
//!
//! The bad files are the good one edited through `toml::Value` (TOML has
//! `nan` and `inf` literals, so a non-finite entry reaches the loader).

use maglev::rigs::bearing::controller_file::{self, ControllerFile, ControllerFileError};
use maglev::rigs::bearing::{design, k_lsdp, BearingRig, BUILT_IN_TEXT};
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
        ControllerFile::from_lsdp(&d, &r, "bearing", Some((0.0, d.margin)))
            .unwrap()
            .to_toml()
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

/// Loads an edited file, expecting a refusal; returns it and its message.
fn refused(t: &toml::Table) -> (ControllerFileError, String) {
    match maglev::rigs::bearing::controller_file::load(&text_of(t)) {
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
    // From the text and from a file.
    let dir = std::env::temp_dir().join(format!("maglev-cf-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("k_lsdp.toml");
    std::fs::write(&path, good_text()).unwrap();
    let from_path = maglev::rigs::bearing::controller_file::load(path.to_str().unwrap()).unwrap();
    let from_text = maglev::rigs::bearing::controller_file::load(good_text()).unwrap();
    std::fs::remove_dir_all(&dir).unwrap();
    assert_eq!(from_path.origin, path.to_str().unwrap());
    assert_eq!(from_text.origin, "(given as text)");
    for l in [&from_path, &from_text] {
        assert_eq!(l.discrete(), &want, "discrete part not bit-identical");
        assert_eq!(
            l.file.continuous, d.controller,
            "continuous part not bit-identical"
        );
        assert_eq!(l.discrete().order(), 36);
        assert_eq!(l.sample_time_s(), 2e-4);
        assert_eq!(l.file.discretisation.method, "tustin");
        assert_eq!(l.file.provenance.gamma_vertical, Some(7.0796));
        assert_eq!(l.file.provenance.gamma_horizontal, Some(4.4222));
        assert_eq!(l.file.rig.source, "bearing");
        // Checked at the built-in rig's spin, 10000 rpm, with the stack's delay.
        assert_eq!(l.checks.len(), 1);
        assert_eq!(l.checks[0].spin_rpm, 10000.0);
        assert_eq!(l.checks[0].eigenvalues.len(), 12 + 36 + 4);
        let rho = l.worst_spectral_radius();
        assert!(rho > 0.99 && rho < 0.995, "spectral radius {rho}");
    }
    // A runner made from it computes what the design's discretisation does.
    let mut a = from_text.runner();
    let mut b = maglev::rigs::bearing::ControllerRunner::new(&want);
    for k in 0..50 {
        let y = [1e-6 * (k as f64).sin(), 2e-7, -3e-7, 1e-7];
        assert_eq!(a.step(y), b.step(y));
    }
}

#[test]
fn unknown_fields_are_refused_by_name() {
    for (sec, key) in [
        (None, "comment"),
        (Some("provenance"), "gamma_diagonal"),
        (Some("discrete"), "prewarp_hz"),
        (Some("convention"), "sign"),
        (Some("rig"), "spin_rpm"),
    ] {
        let mut t = table();
        let target = match sec {
            None => &mut t,
            Some(s) => section(&mut t, s),
        };
        target.insert(key.to_string(), toml::Value::Integer(1));
        let (e, m) = refused(&t);
        assert!(matches!(e, ControllerFileError::Parse { .. }), "{m}");
        assert!(m.contains("unknown field") && m.contains(key), "{key}: {m}");
    }
    let mut t = table();
    section(&mut t, "discrete").remove("sample_time_s");
    let (_, m) = refused(&t);
    assert!(
        m.contains("missing field") && m.contains("sample_time_s"),
        "{m}"
    );
}

#[test]
fn inconsistent_shapes_are_refused_naming_the_matrix() {
    // A ragged row.
    let mut t = table();
    row(&mut t, "discrete", "a", 7).pop();
    let (e, m) = refused(&t);
    assert!(
        matches!(&e, ControllerFileError::Ragged { matrix, row: 7, len: 35, expected: 36, .. } if matrix == "discrete.a"),
        "{m}"
    );
    assert!(m.contains("row 7 of discrete.a has 35 entries"), "{m}");
    // A not square: a row missing from A alone.
    let mut t = table();
    rows(&mut t, "continuous", "a").pop();
    let (e, m) = refused(&t);
    assert!(
        matches!(&e, ControllerFileError::Shape { matrix, rows: 35, cols: 36, .. } if matrix == "continuous.a"),
        "{m}"
    );
    assert!(m.contains("expected 35x35"), "{m}");
    // B with a row too many for A.
    let mut t = table();
    let extra = rows(&mut t, "discrete", "b")[0].clone();
    rows(&mut t, "discrete", "b").push(extra);
    let (_, m) = refused(&t);
    assert!(m.contains("discrete.b is 37x4, expected 36x4"), "{m}");
}

#[test]
fn a_controller_that_is_not_4_by_4_is_refused() {
    // 3 inputs: a column of B and of D gone.
    let mut t = table();
    for r in 0..36 {
        row(&mut t, "discrete", "b", r).pop();
    }
    let (e, m) = refused(&t);
    assert!(
        matches!(&e, ControllerFileError::Shape { matrix, rows: 36, cols: 3, .. } if matrix == "discrete.b"),
        "{m}"
    );
    assert!(m.contains("expected 36x4") && m.contains("g_l1"), "{m}");
    // 5 outputs: a row of C added.
    let mut t = table();
    let extra = rows(&mut t, "continuous", "c")[0].clone();
    rows(&mut t, "continuous", "c").push(extra);
    let (_, m) = refused(&t);
    assert!(m.contains("continuous.c is 5x36, expected 4x36"), "{m}");
    assert!(m.contains("e_l1"), "{m}");
    // D 4x5.
    let mut t = table();
    for r in 0..4 {
        row(&mut t, "discrete", "d", r).push(toml::Value::Float(0.0));
    }
    let (_, m) = refused(&t);
    assert!(m.contains("discrete.d is 4x5, expected 4x4"), "{m}");
    // The convention's names must be the rig's 4 signals, in order.
    let mut t = table();
    let names = section(&mut t, "convention")
        .get_mut("inputs")
        .and_then(|v| v.as_array_mut())
        .unwrap();
    names.pop();
    let (e, m) = refused(&t);
    assert!(matches!(e, ControllerFileError::Invalid { .. }), "{m}");
    assert!(m.contains("convention.inputs") && m.contains("g_r3"), "{m}");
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
        let e = maglev::rigs::bearing::controller_file::load(&text).unwrap_err();
        let m = e.to_string();
        let name = format!("{sec}.{key}");
        assert!(
            matches!(&e, ControllerFileError::NotFinite { matrix, row, col, .. }
                if *matrix == name && *row == r && *col == c),
            "{m}"
        );
        assert!(
            m.contains(&format!("{name}[{r}][{c}] = {shown}")) && m.contains("not a finite number"),
            "{m}"
        );
    }
    // A non-finite sample time too.
    let mut t = table();
    section(&mut t, "discrete").insert("sample_time_s".into(), toml::Value::Float(f64::NAN));
    let (_, m) = refused(&t);
    assert!(m.contains("discrete.sample_time_s = NaN"), "{m}");
}

#[test]
fn an_unstable_closed_loop_is_refused_naming_the_eigenvalue() {
    // The same controller with negative feedback (u = −K y), declared as
    // designed discrete so that only the stability check can catch it.
    let mut t = table();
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
    let ControllerFileError::Unstable(u) = e else {
        panic!("not refused as unstable: {m}")
    };
    let (spin_rpm, modulus, re, im, unstable, total) =
        (u.spin_rpm, u.modulus, u.re, u.im, u.unstable, u.total);
    println!("{m}");
    assert_eq!(spin_rpm, 10000.0, "the rig's spin");
    assert!(
        modulus > 1.0 && (re.hypot(im) - modulus).abs() < 1e-12,
        "{m}"
    );
    assert!(unstable >= 1 && total == 52, "{m}");
    assert!(
        m.contains("at 10000 rpm")
            && m.contains("is unstable: eigenvalue z = ")
            && m.contains("one-step delay")
            && m.contains("supervisor design"),
        "{m}"
    );
}

#[test]
fn the_spin_of_the_rig_it_is_loaded_for_decides_stability() {
    // K_LSDP's sampled loop loses stability as the spin grows (spectral
    // radius 0.9912 at 0 rpm, 0.9945 at 20000 rpm): find where and check
    // that a rig spinning beyond it refuses the same file.
    let radius = |rpm: f64| {
        let text = BUILT_IN_TEXT.replace("rpm = 10000.0 ", &format!("rpm = {rpm:.1} "));
        let r = BearingRig::parse(&text, "t").unwrap();
        match controller_file::load_for_rig(good_text(), &r) {
            Ok(l) => (l.worst_spectral_radius(), None),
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
    // A spin profile is checked at each of its points.
    let text = BUILT_IN_TEXT.replace(
        "rpm = 10000.0 ",
        "profile = [[0.0, 10000.0], [1.0, 100000.0]] ",
    );
    let r = BearingRig::parse(&text, "t").unwrap();
    let m = controller_file::load_for_rig(good_text(), &r)
        .unwrap_err()
        .to_string();
    assert!(m.contains("at 100000 rpm"), "{m}");
}

#[test]
fn sample_time_rate_and_convention_must_be_the_stacks() {
    let mut t = table();
    section(&mut t, "discrete").insert("sample_time_s".into(), toml::Value::Float(1e-4));
    let (_, m) = refused(&t);
    assert!(
        m.contains("discrete.sample_time_s = 0.0001") && m.contains("0.0002"),
        "{m}"
    );
    // The rig the file is loaded for controls at another rate.
    let text = BUILT_IN_TEXT.replace("control_rate_hz = 5000.0", "control_rate_hz = 10000.0");
    let r = BearingRig::parse(&text, "t").unwrap();
    let m = controller_file::load_for_rig(good_text(), &r)
        .unwrap_err()
        .to_string();
    assert!(
        m.contains("rig.control_rate_hz = 5000") && m.contains("10000"),
        "{m}"
    );
    let mut t = table();
    section(&mut t, "convention").insert("feedback".into(), toml::Value::String("negative".into()));
    let (_, m) = refused(&t);
    assert!(
        m.contains("convention.feedback") && m.contains("u = K y"),
        "{m}"
    );
    let mut t = table();
    section(&mut t, "convention").insert("input_unit".into(), toml::Value::String("mm".into()));
    let (_, m) = refused(&t);
    assert!(m.contains("convention.input_unit = \"mm\""), "{m}");
    let mut t = table();
    t.insert("version".into(), toml::Value::Integer(2));
    let (_, m) = refused(&t);
    assert!(m.contains("version = 2") && m.contains("version 1"), "{m}");
}

#[test]
fn a_discrete_part_that_is_not_the_tustin_of_the_continuous_is_refused() {
    let mut t = table();
    let v = row(&mut t, "discrete", "a", 0)[0].as_float().unwrap();
    row(&mut t, "discrete", "a", 0)[0] = toml::Value::Float(v * (1.0 + 1e-4));
    let (e, m) = refused(&t);
    assert!(matches!(e, ControllerFileError::Inconsistent { .. }), "{m}");
    assert!(m.contains("not the Tustin transform"), "{m}");
}

#[test]
fn a_missing_file_or_a_rig_of_another_kind_is_refused() {
    let e = maglev::rigs::bearing::controller_file::load("/nonexistent/k.toml").unwrap_err();
    let m = e.to_string();
    assert!(matches!(e, ControllerFileError::Read { .. }), "{m}");
    assert!(
        m.contains("/nonexistent/k.toml") && m.contains("--out FILE"),
        "{m}"
    );
    let mut t = table();
    section(&mut t, "rig").insert("source".into(), toml::Value::String("suspension".into()));
    let (e, m) = refused(&t);
    assert!(matches!(e, ControllerFileError::Rig { .. }), "{m}");
    assert!(
        m.contains("suspension rig") && m.contains("a bearing controller needs a bearing rig"),
        "{m}"
    );
    let mut t = table();
    section(&mut t, "rig").insert("source".into(), toml::Value::String("bearnig".into()));
    let (_, m) = refused(&t);
    assert!(m.contains("no rig named 'bearnig'"), "{m}");
    let (e, m) = match maglev::rigs::bearing::controller_file::load("format = 3\n") {
        Err(e) => {
            let m = e.to_string();
            (e, m)
        }
        Ok(_) => panic!("accepted"),
    };
    assert!(matches!(e, ControllerFileError::Parse { .. }), "{m}");
}
