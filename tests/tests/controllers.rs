//! Bringing a controller as a file: `design --out` runs in processes as
//! the built-in controller does, and a controller designed in
//! python-control from the documented interface (`rig show --json`)
//! levitates the suspension and tracks the square wave, its closed-loop
//! poles as python-control has them.

use maglev_tests::{read_recording, run_ok, scratch, supervisor, supervisor_ok, unique_name};
use serde_json::Value;
use std::path::Path;
use std::process::Command;

fn repo() -> &'static Path {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
}

#[test]
fn the_suspensions_design_file_records_the_built_in_bytes_in_lockstep() {
    let dir = scratch("ctrl-bytes");
    let k = dir.join("k.toml");
    let k = k.to_str().expect("utf-8");
    supervisor_ok(&["design", "--rig", "suspension", "--out", k]);
    let mut files = vec![];
    for (tag, extra) in [("built-in", vec![]), ("file", vec!["--controller", k])] {
        let csv = dir.join(format!("{tag}.csv"));
        let mut args = vec![
            "--rig",
            "suspension",
            "--clock",
            "lockstep",
            "--duration",
            "1",
            "--reference",
            "square:6mm:0.75mm:1Hz",
            "--record",
            csv.to_str().expect("utf-8"),
        ];
        args.extend(extra);
        run_ok(&unique_name(&format!("cb{tag}")), &args);
        files.push(std::fs::read(&csv).expect("recording"));
    }
    assert!(
        files[0] == files[1],
        "the design's file records other bytes"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// The example script designs an LQR from `rig show --json` and writes the
/// file; `rig check` reports the continuous closed-loop poles, which equal
/// python-control's to 4 digits; the run levitates and tracks.
#[test]
fn an_lqr_from_python_control_levitates_and_tracks_the_square_wave() {
    let dir = scratch("ctrl-lqr");
    let iface = dir.join("iface.json");
    let out = supervisor_ok(&["rig", "show", "suspension", "--json"]);
    std::fs::write(&iface, &out.stdout).expect("write interface");
    let file = dir.join("lqr.toml");
    let py = Command::new("python3")
        .arg(repo().join("examples/python/lqr_suspension.py"))
        .args([&iface, &file])
        .output()
        .expect("python3 runs (CI installs python-control)");
    assert!(
        py.status.success(),
        "the LQR example failed (pip install control): {}",
        String::from_utf8_lossy(&py.stderr)
    );
    let mut want: Vec<(f64, f64)> = String::from_utf8_lossy(&py.stdout)
        .lines()
        .map(|l| {
            let mut it = l
                .split_whitespace()
                .map(|x| x.parse::<f64>().expect("number"));
            (it.next().expect("re"), it.next().expect("im"))
        })
        .collect();
    want.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
    let file_s = file.to_str().expect("utf-8");
    let out = supervisor_ok(&["rig", "check", "suspension", file_s, "--json"]);
    let report: Value = serde_json::from_slice(&out.stdout).expect("rig check --json");
    let got: Vec<(f64, f64)> = report["continuous_poles"]
        .as_array()
        .expect("continuous poles")
        .iter()
        .map(|p| (p[0].as_f64().expect("re"), p[1].as_f64().expect("im")))
        .collect();
    assert_eq!(got.len(), want.len(), "{report}");
    for (g, w) in got.iter().zip(&want) {
        let scale = (w.0 * w.0 + w.1 * w.1).sqrt();
        let err = ((g.0 - w.0).powi(2) + (g.1 - w.1).powi(2)).sqrt();
        assert!(err <= 5e-5 * scale, "pole {g:?} vs python-control's {w:?}");
    }
    assert!(report["spectral_radius"].as_f64().expect("radius") < 1.0);

    let csv = dir.join("lqr.csv");
    run_ok(
        &unique_name("clqr"),
        &[
            "--rig",
            "suspension",
            "--clock",
            "lockstep",
            "--duration",
            "4",
            "--reference",
            "square:6mm:0.75mm:1Hz",
            "--controller",
            file_s,
            "--record",
            csv.to_str().expect("utf-8"),
        ],
    );
    let rec = read_recording(&csv);
    let col = |n: &str| &rec.data[rec.columns.iter().position(|c| *c == n).expect(n)];
    let (t, gap, reference) = (col("t_s"), col("gap_m"), col("reference_m"));
    let mut checked = 0;
    for k in 0..t.len() {
        // The last 0.1 s of each half period: settled on the reference.
        let phase = (t[k] % 0.5) / 0.5;
        if t[k] > 1.0 && phase > 0.8 {
            assert!(
                (gap[k] - reference[k]).abs() < 5e-5,
                "t = {} s: gap {} m, reference {} m",
                t[k],
                gap[k],
                reference[k]
            );
            checked += 1;
        }
        assert!(gap[k] > 0.001, "t = {} s: the mass hit the magnet", t[k]);
    }
    assert!(checked > 1000, "{checked} rows checked");
    // An unstable variant (the gap's gain turned) is refused before anything starts.
    let text = std::fs::read_to_string(&file).expect("file");
    let d_line = text.lines().find(|l| l.starts_with("d = [[")).expect("d");
    let flipped = d_line.replacen("[[", "[[-", 1);
    let bad = dir.join("bad.toml");
    std::fs::write(&bad, text.replace(d_line, &flipped)).expect("write");
    let out = supervisor(&["rig", "check", "suspension", bad.to_str().expect("utf-8")]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("is unstable: eigenvalue z ="), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}
