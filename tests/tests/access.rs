//! Who may touch a stack: its files are its user's alone (no group or
//! other bits, in /dev/shm and under its root), and another user's
//! `ctl`/`monitor` is refused with "permission denied" and the path.

use maglev_tests::{as_nobody, assert_nothing_left, unique_name, wait_exit};
use std::os::unix::fs::MetadataExt;
use std::path::PathBuf;
use std::time::Duration;

/// Every entry of stack `name` whose mode has group or other bits, with
/// its mode; and how many entries were looked at.
fn not_private(name: &str) -> (Vec<(PathBuf, u32)>, usize) {
    let stack = maglev_bus::StackName::new(name).expect("valid stack name");
    let prefix = stack.prefix();
    let mut entries: Vec<PathBuf> = std::fs::read_dir(maglev_bus::stack::SHM_DIR)
        .expect("read /dev/shm")
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().starts_with(&prefix))
        .map(|e| e.path())
        .collect();
    let mut todo = vec![stack.root_path()];
    while let Some(dir) = todo.pop() {
        entries.push(dir.clone());
        for e in std::fs::read_dir(&dir)
            .expect("read the stack's root")
            .flatten()
        {
            if e.file_type().is_ok_and(|t| t.is_dir()) {
                todo.push(e.path());
            } else {
                entries.push(e.path());
            }
        }
    }
    let bad = entries
        .iter()
        .filter_map(|p| {
            let mode = p.symlink_metadata().ok()?.mode() & 0o7777;
            (mode & 0o077 != 0).then(|| (p.clone(), mode))
        })
        .collect();
    (bad, entries.len())
}

#[test]
fn a_stacks_files_are_its_users_alone_and_another_user_is_told_so() {
    let name = unique_name("access");
    let mut sup = maglev_tests::spawn_run(&name, &["--clock", "lockstep"]);
    // A ctl and a monitor of the owner add their own nodes' files.
    let ok = maglev_tests::supervisor(&["ctl", "--name", &name, "status"]);
    assert!(
        ok.status.success(),
        "{}",
        String::from_utf8_lossy(&ok.stderr)
    );
    let mon =
        maglev_tests::supervisor(&["monitor", "--name", &name, "--json", "--duration", "0.5"]);
    assert!(
        mon.status.success(),
        "{}",
        String::from_utf8_lossy(&mon.stderr)
    );

    let (bad, looked_at) = not_private(&name);
    assert!(looked_at > 20, "only {looked_at} entries: is the stack up?");
    assert!(bad.is_empty(), "group or other bits on {bad:#?}");

    let root = maglev_bus::StackName::new(&name)
        .expect("valid stack name")
        .root_path();
    for args in [
        vec!["ctl", "--name", &name, "status"],
        vec!["monitor", "--name", &name, "--json", "--duration", "2"],
    ] {
        let Some(out) = as_nobody(&args) else {
            eprintln!("not root or no setpriv: another user's attach is not tried");
            break;
        };
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            !out.status.success(),
            "{args:?} as nobody was let in: {err}"
        );
        assert!(
            err.contains("permission denied") && err.contains(&root.display().to_string()),
            "{args:?} as nobody: {err}"
        );
    }

    // SAFETY: SIGTERM to the supervisor this test started.
    unsafe { libc::kill(sup.id() as libc::pid_t, libc::SIGTERM) };
    let status = wait_exit(&mut sup, Duration::from_secs(10));
    assert!(status.success(), "SIGTERM gave {status}");
    assert_nothing_left(&name);
}

/// A file another user put in `/dev/shm` under a stack's name squats it:
/// `run` of that name is refused (exit 1), naming the file and its owner,
/// and the file is left alone; root's run too, since names are per host
/// and the file may be that user's running stack.
#[test]
fn a_squatted_name_is_refused_naming_its_owner_and_left_alone() {
    // SAFETY: geteuid has no preconditions.
    if unsafe { libc::geteuid() } != 0 {
        eprintln!("not root: no file of another user's can be made");
        return;
    }
    let name = unique_name("squat");
    let stack = maglev_bus::StackName::new(&name).expect("valid stack name");
    let squat = PathBuf::from(maglev_bus::stack::SHM_DIR).join(format!("{}squat", stack.prefix()));
    std::fs::write(&squat, b"").expect("the squatting file");
    std::os::unix::fs::chown(&squat, Some(65534), Some(65534)).expect("chown");
    for args in [
        vec![
            "run",
            "--name",
            &name,
            "--clock",
            "lockstep",
            "--duration",
            "0.1",
        ],
        vec!["clean", "--name", &name],
    ] {
        let out = maglev_tests::supervisor(&args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{args:?}: {err}");
        assert!(
            err.contains("permission denied")
                && err.contains(&squat.display().to_string())
                && err.contains("uid 65534"),
            "{args:?}: {err}"
        );
        assert!(squat.exists(), "{args:?} removed another user's file");
    }
    std::fs::remove_file(&squat).expect("remove the squatting file");
    assert_nothing_left(&name);
}
