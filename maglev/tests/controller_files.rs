//! The controller file format every rig reads
//! (`maglev::rigs::controller_file`): what it accepts, what it refuses and
//! how it says so, and that a file runs the law it describes.

use maglev::rigs::controller_file::{self, FileError, LinearLaw, RigFile};
use maglev::rigs::interface::{ControllerInterface, RigInterface};
use maglev::rigs::suspension::SuspensionRig;
use std::path::PathBuf;

fn suspension() -> (SuspensionRig, ControllerInterface) {
    let rig = SuspensionRig::load("suspension").expect("built-in rig");
    let iface = rig.controller_interface();
    (rig, iface)
}

/// A static law of the suspension: `u - u0 = D (y - y0)` over gap,
/// velocity, current and reference, with the gains of Table 2 (eq. 10 in
/// deviations), which the rig's own check holds stable.
fn table2_d(rig: &SuspensionRig) -> [f64; 4] {
    let d = maglev::rigs::suspension::model::Design::from_rig(rig);
    let (x0, i0, e0) = (d.base.x0, d.base.i0, d.base.e0);
    [d.k, d.kv, -d.ki, -d.k + d.ki * i0 / x0 + e0 / x0]
}

fn static_file(rig: &SuspensionRig, d: [f64; 4], extra: &str) -> String {
    let iface = rig.controller_interface();
    let y0: Vec<String> = iface
        .measurements
        .iter()
        .map(|m| format!("{:e}", m.operating))
        .chain(std::iter::once(format!(
            "{:e}",
            iface.reference.as_ref().expect("reference").operating
        )))
        .collect();
    format!(
        r#"format = "maglev-controller"
version = 1

[rig]
kind = "suspension"
control_rate_hz = {rate}

[signals]
inputs = ["gap_meas_m", "velocity_meas_m_s", "current_meas_a", "reference_m"]
input_units = ["m", "m/s", "A", "m"]
input_operating = [{y0}]
outputs = ["command_v"]
output_units = ["V"]
output_operating = [{u0:e}]
{extra}
[continuous]
method = "zoh"
d = [[{d0:e}, {d1:e}, {d2:e}, {d3:e}]]
"#,
        rate = iface.rate_hz,
        y0 = y0.join(", "),
        u0 = iface.commands[0].operating,
        d0 = d[0],
        d1 = d[1],
        d2 = d[2],
        d3 = d[3],
    )
}

/// A controller file in the temporary directory, removed when dropped.
struct TempFile(PathBuf);

impl std::ops::Deref for TempFile {
    type Target = std::path::Path;
    fn deref(&self) -> &std::path::Path {
        &self.0
    }
}

impl Drop for TempFile {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

fn write(tag: &str, text: &str) -> TempFile {
    let p = std::env::temp_dir().join(format!("maglev-cf-{}-{tag}.toml", std::process::id()));
    std::fs::write(&p, text).expect("write");
    TempFile(p)
}

fn load(tag: &str, text: &str) -> Result<RigFile, FileError> {
    let (_, iface) = suspension();
    let p = write(tag, text);
    controller_file::load_for(p.to_str().expect("utf-8"), &iface)
}

fn refused(tag: &str, text: &str) -> String {
    match load(tag, text) {
        Ok(_) => panic!("{tag}: accepted"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn a_static_law_runs_as_eq_10_does() {
    let (rig, _) = suspension();
    let d = table2_d(&rig);
    let RigFile::Linear(k) = load("eq10", &static_file(&rig, d, "")).expect("accepted") else {
        panic!("not linear");
    };
    // Its continuous loop has Table 2's poles: those of A + B [K, Kv, -Ki].
    let poles = k.continuous_poles.clone().expect("continuous part");
    assert_eq!(poles.len(), 3);
    assert!(k.sampled.is_stable());
    let design = maglev::rigs::suspension::model::Design::from_rig(&rig);
    let law = maglev::rigs::suspension::model::StateFeedback::from_design(&design);
    let mut lin = LinearLaw::new(&k);
    for (x, v, i, r) in [
        (0.006, 0.0, 0.7224, 0.006),
        (0.0065, -0.01, 0.8, 0.006),
        (0.005, 0.02, 0.6, 0.00525),
    ] {
        let want = law.voltage(x, v, i, r);
        let got = lin.step(&[x, v, i], r).expect("finite")[0];
        assert!(
            (got - want).abs() <= 1e-9 * want.abs().max(1.0),
            "{got} vs {want}"
        );
    }
    // A NaN input gives no command.
    assert!(lin.step(&[f64::NAN, 0.0, 0.7], 0.006).is_none());
}

#[test]
fn bad_files_are_refused_naming_the_problem() {
    let (rig, _) = suspension();
    let d = table2_d(&rig);
    let good = static_file(&rig, d, "");
    let cases: Vec<(&str, String, &str)> = vec![
        (
            "unknown-field",
            good.replace("[signals]\n", "[signals]\ngains = 3\n"),
            "unknown field `gains`",
        ),
        (
            "nan",
            good.replace(&format!("{:e}, ", d[1]), "nan, "),
            "continuous.d[0][1] = NaN is not a finite number",
        ),
        (
            "shape",
            good.replace(&format!(", {:e}]]", d[3]), "]]"),
            "continuous.d is 1x3, expected 1x4",
        ),
        (
            "name",
            good.replace("\"velocity_meas_m_s\",", "\"speed\","),
            "signals.inputs[1] = \"speed\" is not a signal of rig 'suspension'",
        ),
        (
            "unit",
            good.replace("input_units = [\"m\",", "input_units = [\"mm\","),
            "signals.input_units[0] = \"mm\" must be \"m\"",
        ),
        (
            "output",
            good.replace("outputs = [\"command_v\"]", "outputs = [\"coil_v\"]"),
            "signals.outputs[0] = \"coil_v\" is not a command of rig 'suspension'",
        ),
        (
            "kind",
            good.replace("kind = \"suspension\"", "kind = \"ball\""),
            "rig.kind = \"ball\" is another kind of rig: this one is a suspension rig",
        ),
        (
            "rate",
            good.replace("control_rate_hz = 5000", "control_rate_hz = 1000"),
            "rig.control_rate_hz = 1000 differs from the control rate of rig 'suspension', 5000 Hz",
        ),
        (
            "method",
            good.replace("method = \"zoh\"", "method = \"euler\""),
            "continuous.method = \"euler\" must be one of [\"tustin\", \"zoh\"]",
        ),
        (
            "no-parts",
            good[..good.find("[continuous]").expect("part")].to_string(),
            "continuous = (missing) or [discrete] is needed",
        ),
        (
            "version",
            good.replace("version = 1", "version = 2"),
            "version = 2 is not supported",
        ),
    ];
    for (tag, text, want) in cases {
        let e = refused(tag, &text);
        assert!(e.contains(want), "{tag}: {e}");
    }
}

/// The gains of Table 2 with the sign of K turned: the gap's feedback
/// pushes the mass away from the nominal gap, and the check names the
/// growing mode.
#[test]
fn an_unstable_loop_is_refused_with_its_eigenvalue() {
    let (rig, _) = suspension();
    let mut d = table2_d(&rig);
    d[0] = -d[0];
    let e = refused("unstable", &static_file(&rig, d, ""));
    assert!(
        e.contains("the sampled closed loop with the linearised plant of rig 'suspension'")
            && e.contains("is unstable: eigenvalue z =")
            && e.contains("a mode growing at"),
        "{e}"
    );
}

/// A discrete part beside the continuous one must be the transform its
/// method names; a direct one is taken as it is.
#[test]
fn a_discrete_part_is_checked_against_its_method() {
    let (rig, iface) = suspension();
    let d = table2_d(&rig);
    let ts = 1.0 / iface.rate_hz;
    let discrete = |d0: f64, method: &str| {
        format!(
            "\n[discrete]\nmethod = \"{method}\"\nsample_time_s = {ts:e}\nd = [[{d0:e}, {:e}, {:e}, {:e}]]\n",
            d[1], d[2], d[3]
        )
    };
    let base = static_file(&rig, d, "");
    assert!(load("zoh-same", &format!("{base}{}", discrete(d[0], "zoh"))).is_ok());
    let e = refused(
        "zoh-other",
        &format!("{base}{}", discrete(1.01 * d[0], "zoh")),
    );
    assert!(
        e.contains("is not the zoh transform of [continuous]"),
        "{e}"
    );
    // Only a direct discrete part: no continuous poles to report.
    let only =
        base[..base.find("[continuous]").expect("part")].to_string() + &discrete(d[0], "direct");
    let RigFile::Linear(k) = load("direct", &only).expect("accepted") else {
        panic!("not linear");
    };
    assert!(k.continuous_poles.is_none());
    let bad_ts = only.replace(&format!("sample_time_s = {ts:e}"), "sample_time_s = 1e-3");
    let e = refused("direct-ts", &bad_ts);
    assert!(
        e.contains("discrete.sample_time_s = 0.001 must be 1 / rig.control_rate_hz"),
        "{e}"
    );
}

/// The suspension's own law: `design --out`'s file reads back to the
/// design's gains, and a law with unknown fields or an unstable gain is
/// refused.
#[test]
fn the_suspension_law_file_round_trips_and_is_checked() {
    use maglev::rigs::suspension::control::{Law, SuspensionController};
    use maglev::rigs::RigDesign;
    let (rig, _) = suspension();
    let text = rig.controller_file().expect("file").expect("a file");
    let p = write("law", &text);
    let c = SuspensionController::from_file(&rig, p.to_str().expect("utf-8")).expect("accepted");
    let design = maglev::rigs::suspension::model::Design::from_rig(&rig);
    match c.law {
        Law::StateFeedback(law) => {
            assert_eq!(
                law,
                maglev::rigs::suspension::model::StateFeedback::from_design(&design)
            )
        }
        Law::Linear(_) => panic!("a law file runs the law"),
    }
    let try_text = |tag: &str, t: String| {
        let p = write(tag, &t);
        SuspensionController::from_file(&rig, p.to_str().expect("utf-8"))
            .err()
            .map(|e| e.to_string())
            .unwrap_or_else(|| panic!("{tag}: accepted"))
    };
    let e = try_text("law-extra", text.replace("[law]\n", "[law]\nkp = 1.0\n"));
    assert!(e.contains("[law]: unknown field `kp`"), "{e}");
    let e = try_text("law-sign", text.replace("\nk = ", "\nk = -"));
    assert!(e.contains("is unstable: eigenvalue"), "{e}");
    let e = try_text(
        "law-name",
        text.replace("name = \"state-feedback\"", "name = \"pid\""),
    );
    assert!(
        e.contains("law.name = \"pid\" is not a law of rig 'suspension'"),
        "{e}"
    );
}
