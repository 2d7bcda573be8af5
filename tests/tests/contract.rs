//! The controller contract (`supervisor contract`), generated from the
//! Rust types, read by the other side's own tools: the Python module's
//! ctypes structures and the C header's structs have the sizes and
//! offsets Rust has (each checks them itself: ctypes on import, the C
//! compiler by `_Static_assert`), for every built-in rig.

use maglev::rigs::registry::BUILT_IN;
use maglev_tests::{scratch, supervisor_ok};
use serde_json::Value;
use std::process::Command;

#[test]
fn every_rigs_contract_has_rusts_layouts_in_python_and_in_c() {
    let dir = scratch("contract");
    for (name, _) in BUILT_IN {
        let json = supervisor_ok(&["contract", "--rig", name, "--json"]);
        let contract: Value = serde_json::from_slice(&json.stdout).expect("contract --json");
        assert_eq!(contract["version"], 2);
        let layouts = contract["layouts"].as_array().expect("layouts");
        let services = contract["services"].as_array().expect("services");
        assert_eq!(services.len(), 3, "{name}");
        assert!(services.iter().any(|s| s["direction"] == "publish"
            && s["name"].as_str().is_some_and(|n| n.ends_with("/command"))));

        // Python: the module checks its layouts on import; then its
        // ctypes sizes and offsets are compared with the JSON's.
        let module = format!("contract_{name}");
        let py = supervisor_ok(&["contract", "--rig", name, "--python"]);
        std::fs::write(dir.join(format!("{module}.py")), &py.stdout).expect("write module");
        let script = format!(
            "import ctypes, json, sys\nsys.path.insert(0, {dir:?})\nimport {module} as m\n\
             out = {{}}\nfor n in {names:?}:\n    c = getattr(m, n)\n    \
             out[n] = [ctypes.sizeof(c), c.TYPE_NAME, [[f, getattr(c, f).offset] for f, _ in c._fields_]]\n\
             print(json.dumps(out))\n",
            dir = dir.display().to_string(),
            names = layouts
                .iter()
                .map(|l| l["name"].as_str().expect("name").to_string())
                .collect::<Vec<_>>(),
        );
        let out = Command::new("python3")
            .args(["-c", &script])
            .output()
            .expect("python3 runs");
        assert!(
            out.status.success(),
            "{name}: the Python module refused its layouts: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let seen: Value = serde_json::from_slice(&out.stdout).expect("python's JSON");
        for l in layouts {
            let n = l["name"].as_str().expect("name");
            let got = &seen[n];
            assert_eq!(got[0], l["size"], "{name} {n}: size");
            assert_eq!(got[1], l["type_name"], "{name} {n}: type name");
            let fields: Vec<(String, u64)> = l["fields"]
                .as_array()
                .expect("fields")
                .iter()
                .map(|f| {
                    (
                        f["name"].as_str().expect("f").to_string(),
                        f["offset"].as_u64().expect("o"),
                    )
                })
                .collect();
            let py_fields: Vec<(String, u64)> = got[2]
                .as_array()
                .expect("python fields")
                .iter()
                .map(|f| {
                    (
                        f[0].as_str().expect("f").to_string(),
                        f[1].as_u64().expect("o"),
                    )
                })
                .collect();
            assert_eq!(py_fields, fields, "{name} {n}: fields");
        }

        // C: the header's _Static_asserts hold for the C compiler.
        let header = dir.join(format!("{name}.h"));
        let c = supervisor_ok(&["contract", "--rig", name, "--c"]);
        std::fs::write(&header, &c.stdout).expect("write header");
        let source = dir.join(format!("{name}.c"));
        std::fs::write(
            &source,
            format!(
                "#include {:?}\nint main(void) {{ return 0; }}\n",
                header.display().to_string()
            ),
        )
        .expect("write source");
        let out = Command::new("cc")
            .args(["-std=c11", "-Wall", "-Werror", "-c", "-o"])
            .arg(dir.join(format!("{name}.o")))
            .arg(&source)
            .output()
            .expect("cc runs");
        assert!(
            out.status.success(),
            "{name}: the C header does not compile: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}
