//! The info file of a running stack, `/tmp/maglev/STACK/supervisor.json`:
//! who runs it (the supervisor's pid and start), its rig, clock and the
//! command that started it, and whether it is still starting. Every
//! command that starts a stack (`run`, `latency`, `soak`, `tune --clock
//! realtime`) writes it once the stack's root is its own ([`publish`],
//! after the reclaim, as `starting`), marks it `running` once its
//! children run and it answers `ctl` ([`mark_running`]), and removes it
//! when it ends ([`InfoGuard`]; the root goes with the stack's other
//! files).
//! `supervisor list` reads them all ([`scan`]) and keeps those whose
//! supervisor still runs; one left by a supervisor that was killed is
//! stale, and left for the next start of its name or `clean` to remove.

use anyhow::Context;
use maglev_bus::StackName;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The file's name in a stack's root.
pub const INFO_FILE: &str = "supervisor.json";

/// What a running stack says about itself.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StackInfo {
    pub stack: String,
    /// The rig's name (its rig file's `[rig] name`).
    pub rig: String,
    /// The rig's kind: suspension, pushpull, bearing.
    pub kind: String,
    /// realtime or lockstep.
    pub clock: String,
    /// The subcommand that started it: run, latency, soak, tune.
    pub command: String,
    /// The supervisor's pid.
    pub pid: u32,
    /// The supervisor's start, in clock ticks after boot (`/proc/PID/stat`
    /// field 22): tells it from a later process that took its pid.
    #[serde(default)]
    pub pid_start: Option<u64>,
    /// When it started, seconds since the Unix epoch.
    pub started_unix_s: f64,
    /// [`STARTING`] until its children run and it answers `ctl`, then
    /// [`RUNNING`].
    #[serde(default = "running_state")]
    pub state: String,
}

/// [`StackInfo::state`] of a stack whose children are starting.
pub const STARTING: &str = "starting";
/// [`StackInfo::state`] of a stack that runs and answers `ctl`.
pub const RUNNING: &str = "running";

fn running_state() -> String {
    RUNNING.to_string()
}

/// Seconds since the Unix epoch, now.
pub fn unix_now_s() -> f64 {
    maglev_bus::clock::unix_now_ns() as f64 / 1e9
}

impl StackInfo {
    /// This process's info for `stack`, started now.
    pub fn here(stack: &StackName, rig: &str, kind: &str, clock: &str, command: &str) -> StackInfo {
        let pid = std::process::id();
        StackInfo {
            stack: stack.to_string(),
            rig: rig.to_string(),
            kind: kind.to_string(),
            clock: clock.to_string(),
            command: command.to_string(),
            pid,
            pid_start: start_ticks(pid),
            started_unix_s: unix_now_s(),
            state: STARTING.to_string(),
        }
    }

    pub fn is_running(&self) -> bool {
        self.state == RUNNING
    }

    /// Seconds since it started (0 for a start in the future: a clock set back).
    pub fn uptime_s(&self, now_unix_s: f64) -> f64 {
        (now_unix_s - self.started_unix_s).max(0.0)
    }

    /// As `supervisor list --json` shows it.
    pub fn json(&self, now_unix_s: f64) -> serde_json::Value {
        serde_json::json!({
            "name": self.stack,
            "rig": self.rig,
            "kind": self.kind,
            "clock": self.clock,
            "command": self.command,
            "state": self.state,
            "pid": self.pid,
            "uptime_s": crate::output::json_number(self.uptime_s(now_unix_s)),
            "started_unix_s": crate::output::json_number(self.started_unix_s),
        })
    }
}

/// Where `stack`'s info file is.
pub fn path(stack: &StackName) -> PathBuf {
    stack.root_path().join(INFO_FILE)
}

/// Writes `info` to `path` whole (a temporary file renamed into place,
/// mode 0600): a reader sees the old file or the new, never half.
pub fn write_to(path: &Path, info: &StackInfo) -> anyhow::Result<()> {
    let text = serde_json::to_string_pretty(info)? + "\n";
    maglev_bus::stack::write_private(path, text.as_bytes())
        .with_context(|| format!("cannot write {}", path.display()))
}

/// Reads an info file; the error says what is wrong with it.
pub fn read_from(path: &Path) -> Result<StackInfo, String> {
    let text = std::fs::read_to_string(path).map_err(|e| e.to_string())?;
    serde_json::from_str(&text).map_err(|e| format!("not an info file: {e}"))
}

/// Removes the info file when dropped, if it is still this process's.
#[derive(Debug)]
pub struct InfoGuard {
    path: PathBuf,
    pid: u32,
}

impl Drop for InfoGuard {
    fn drop(&mut self) {
        if read_from(&self.path).is_ok_and(|i| i.pid == self.pid) {
            let _ = std::fs::remove_file(&self.path);
        }
    }
}

/// Writes `info` as its stack's info file (making the stack's root, mode
/// 0700, if need be); call it after the stack was reclaimed, so that it
/// is this process's own. The guard removes it.
pub fn publish(info: &StackInfo) -> anyhow::Result<InfoGuard> {
    let stack = StackName::new(&info.stack)?;
    maglev_bus::stack::prepare_root(&stack)
        .with_context(|| format!("cannot create {}", stack.root_path().display()))?;
    let path = path(&stack);
    write_to(&path, info)?;
    Ok(InfoGuard {
        path,
        pid: info.pid,
    })
}

/// Marks this process's info file of `stack` [`RUNNING`]: its children
/// run and it answers `ctl`. Nothing when the file is not this process's;
/// a file that cannot be written is said on stderr, and the run goes on.
pub fn mark_running(stack: &StackName) {
    let path = path(stack);
    if let Ok(mut info) = read_from(&path) {
        if info.pid == std::process::id() {
            info.state = RUNNING.to_string();
            if let Err(e) = write_to(&path, &info) {
                tracing::warn!("{e:#}; `supervisor list` shows the stack as starting");
            }
        }
    }
}

/// Waits until `stack`'s supervisor, if it is starting, runs and answers
/// `ctl`, at most `timeout`: its info then, `None` when no supervisor of
/// it runs (or it has no info file).
pub fn wait_running(stack: &StackName, timeout: std::time::Duration) -> Option<StackInfo> {
    let end = std::time::Instant::now() + timeout;
    loop {
        let info = running(stack)?;
        if info.is_running() || std::time::Instant::now() >= end {
            return Some(info);
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
}

/// Field 22 of `/proc/PID/stat`, the process's start after boot in clock
/// ticks; `None` when there is no such process.
pub fn start_ticks(pid: u32) -> Option<u64> {
    stat_fields(pid)?.get(19)?.parse().ok()
}

/// The fields of `/proc/PID/stat` after the command name (field 3 on).
fn stat_fields(pid: u32) -> Option<Vec<String>> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    let rest = stat.rsplit_once(')')?.1;
    Some(rest.split_whitespace().map(str::to_string).collect())
}

/// Whether process `pid` runs (exists and is not a zombie).
pub fn process_runs(pid: u32) -> bool {
    stat_fields(pid).is_some_and(|f| f.first().is_some_and(|s| s != "Z" && s != "X"))
}

/// Whether process `pid` runs and is a supervisor (not a process that
/// took the pid of one that died).
pub fn supervisor_runs(pid: u32) -> bool {
    process_runs(pid)
        && std::fs::read_to_string(format!("/proc/{pid}/comm"))
            .is_ok_and(|comm| comm.trim_end() == "supervisor")
}

/// Whether the supervisor `info` names still runs: `Err` says why not.
pub fn check_alive(info: &StackInfo) -> Result<(), String> {
    if !supervisor_runs(info.pid) {
        return Err(format!("supervisor pid {} no longer runs", info.pid));
    }
    match (info.pid_start, start_ticks(info.pid)) {
        (Some(then), Some(now)) if then != now => Err(format!(
            "pid {} is another supervisor now (started at tick {now}, not {then})",
            info.pid
        )),
        _ => Ok(()),
    }
}

/// An info file whose supervisor does not run.
#[derive(Debug, Clone, PartialEq)]
pub struct Stale {
    pub stack: String,
    pub path: PathBuf,
    pub why: String,
}

/// What [`scan`] found.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Listing {
    /// The running stacks, by name.
    pub running: Vec<StackInfo>,
    /// Info files left by a supervisor that no longer runs (or that
    /// cannot be read), by name.
    pub stale: Vec<Stale>,
}

/// The stacks under [`maglev_bus::stack::ROOT_BASE`].
pub fn scan() -> Listing {
    scan_with(Path::new(maglev_bus::stack::ROOT_BASE), &check_alive)
}

/// The stacks under `base`, `alive` judging each info file. A root
/// without an info file (a stack of another kind, or one of another
/// user's that this user may not read) is no stack here and left out.
pub fn scan_with(base: &Path, alive: &dyn Fn(&StackInfo) -> Result<(), String>) -> Listing {
    let mut out = Listing::default();
    let Ok(rd) = std::fs::read_dir(base) else {
        return out;
    };
    for e in rd.filter_map(Result::ok) {
        let name = e.file_name().to_string_lossy().into_owned();
        let path = e.path().join(INFO_FILE);
        let stale = |why: String| Stale {
            stack: name.clone(),
            path: path.clone(),
            why,
        };
        match std::fs::read_to_string(&path) {
            Err(_) => continue,
            Ok(text) => match serde_json::from_str::<StackInfo>(&text) {
                Err(e) => out.stale.push(stale(format!("not an info file: {e}"))),
                Ok(info) if info.stack != name => out.stale.push(stale(format!(
                    "names stack '{}', not its directory's",
                    info.stack
                ))),
                Ok(info) => match alive(&info) {
                    Ok(()) => out.running.push(info),
                    Err(why) => out.stale.push(stale(why)),
                },
            },
        }
    }
    out.running.sort_by(|a, b| a.stack.cmp(&b.stack));
    out.stale.sort_by(|a, b| a.stack.cmp(&b.stack));
    out
}

/// The info of `stack` if its supervisor runs.
pub fn running(stack: &StackName) -> Option<StackInfo> {
    let info = read_from(&path(stack)).ok()?;
    (info.stack == stack.as_str() && check_alive(&info).is_ok()).then_some(info)
}

/// A duration as `list` shows it: 42 s, 3 min 05 s, 2 h 07 min, 3 d 04 h.
pub fn human_duration(s: f64) -> String {
    let s = if s.is_finite() { s.max(0.0) as u64 } else { 0 };
    match s {
        0..60 => format!("{s} s"),
        60..3600 => format!("{} min {:02} s", s / 60, s % 60),
        3600..86400 => format!("{} h {:02} min", s / 3600, s % 3600 / 60),
        _ => format!("{} d {:02} h", s / 86400, s % 86400 / 3600),
    }
}

/// `supervisor list`: one line per running stack under a header, or a
/// line saying there is none. Stale files are not mentioned.
pub fn list_text(l: &Listing, now_unix_s: f64) -> String {
    let stacks: Vec<(Option<&str>, &StackInfo)> = l.running.iter().map(|i| (None, i)).collect();
    stacks_text(&stacks, now_unix_s)
}

/// The table of `list`, with a HOST column first when any stack has a
/// host (`list --connect`: stacks on other machines).
pub fn stacks_text(stacks: &[(Option<&str>, &StackInfo)], now_unix_s: f64) -> String {
    if stacks.is_empty() {
        return "no stack is running\n".to_string();
    }
    let hosts = stacks.iter().any(|(h, _)| h.is_some());
    let show_state = |i: &StackInfo, up: String| match i.is_running() {
        true => up,
        false => format!("{up} ({})", i.state),
    };
    let mut rows: Vec<Vec<String>> = Vec::with_capacity(stacks.len() + 1);
    let header = ["HOST", "STACK", "RIG", "CLOCK", "COMMAND", "PID", "UPTIME"];
    let skip = usize::from(!hosts);
    rows.push(header[skip..].iter().map(|h| h.to_string()).collect());
    for (host, i) in stacks {
        let row = [
            host.unwrap_or("").to_string(),
            i.stack.clone(),
            format!("{} ({})", i.rig, i.kind),
            i.clock.clone(),
            i.command.clone(),
            i.pid.to_string(),
            show_state(i, human_duration(i.uptime_s(now_unix_s))),
        ];
        rows.push(row[skip..].to_vec());
    }
    let mut width = vec![0; rows[0].len()];
    for r in &rows {
        for (w, c) in width.iter_mut().zip(r) {
            *w = (*w).max(c.chars().count());
        }
    }
    let mut t = String::new();
    for r in &rows {
        let mut line = String::new();
        for (i, (c, w)) in r.iter().zip(&width).enumerate() {
            if i + 1 == r.len() {
                line += c;
            } else {
                line += &format!("{c:<w$}  ");
            }
        }
        t += line.trim_end();
        t.push('\n');
    }
    t
}

/// `supervisor list --json`: `{"stacks": [...], "stale": [...]}`.
pub fn list_json(l: &Listing, now_unix_s: f64) -> serde_json::Value {
    serde_json::json!({
        "stacks": l.running.iter().map(|i| i.json(now_unix_s)).collect::<Vec<_>>(),
        "stale": l.stale.iter().map(|s| serde_json::json!({
            "name": s.stack,
            "path": s.path.display().to_string(),
            "why": s.why,
        })).collect::<Vec<_>>(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn info(stack: &str, pid: u32) -> StackInfo {
        StackInfo {
            stack: stack.into(),
            rig: "maglev-suspension".into(),
            kind: "suspension".into(),
            clock: "lockstep".into(),
            command: "run".into(),
            pid,
            pid_start: Some(1234),
            started_unix_s: 1000.0,
            state: RUNNING.into(),
        }
    }

    fn scratch(tag: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("maglev-info-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn an_info_file_round_trips_whole_and_private() {
        use std::os::unix::fs::MetadataExt;
        let d = scratch("rt");
        let p = d.join(INFO_FILE);
        let i = info("a", 42);
        write_to(&p, &i).unwrap();
        assert_eq!(read_from(&p), Ok(i.clone()));
        assert_eq!(std::fs::metadata(&p).unwrap().mode() & 0o777, 0o600);
        // No temporary file is left beside it.
        let names: Vec<_> = std::fs::read_dir(&d)
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names, [INFO_FILE]);
        // Replaced whole.
        let j = StackInfo { pid: 43, ..i };
        write_to(&p, &j).unwrap();
        assert_eq!(read_from(&p).unwrap().pid, 43);
        // An older file without pid_start still reads.
        std::fs::write(
            &p,
            r#"{"stack":"a","rig":"r","kind":"suspension","clock":"realtime","command":"run","pid":7,"started_unix_s":5.0}"#,
        )
        .unwrap();
        let old = read_from(&p).unwrap();
        assert_eq!((old.pid_start, old.state.as_str()), (None, RUNNING));
        std::fs::write(&p, "{").unwrap();
        assert!(read_from(&p).unwrap_err().contains("not an info file"));
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn a_scan_keeps_the_living_and_notes_the_stale() {
        let d = scratch("scan");
        for (name, pid) in [("b", 2), ("a", 1), ("dead", 3)] {
            std::fs::create_dir(d.join(name)).unwrap();
            write_to(&d.join(name).join(INFO_FILE), &info(name, pid)).unwrap();
        }
        // A root without an info file: no stack of ours; a broken file
        // and one naming another stack: stale.
        std::fs::create_dir(d.join("hop")).unwrap();
        std::fs::create_dir(d.join("broken")).unwrap();
        std::fs::write(d.join("broken").join(INFO_FILE), "not json").unwrap();
        std::fs::create_dir(d.join("moved")).unwrap();
        write_to(&d.join("moved").join(INFO_FILE), &info("elsewhere", 1)).unwrap();
        let alive = |i: &StackInfo| {
            if i.pid == 3 {
                Err("supervisor pid 3 no longer runs".to_string())
            } else {
                Ok(())
            }
        };
        let l = scan_with(&d, &alive);
        let names: Vec<&str> = l.running.iter().map(|i| i.stack.as_str()).collect();
        assert_eq!(names, ["a", "b"]);
        let stale: Vec<(&str, &str)> = l
            .stale
            .iter()
            .map(|s| (s.stack.as_str(), s.why.as_str()))
            .collect();
        assert_eq!(stale.len(), 3, "{stale:?}");
        assert_eq!(stale[0].0, "broken");
        assert!(stale[0].1.contains("not an info file"));
        assert_eq!(stale[1], ("dead", "supervisor pid 3 no longer runs"));
        assert!(stale[2].1.contains("elsewhere"), "{stale:?}");
        // A base that does not exist: nothing.
        assert_eq!(scan_with(&d.join("none"), &alive), Listing::default());
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn the_list_shows_the_running_only_and_its_json_the_stale_too() {
        let l = Listing {
            running: vec![
                info("a", 1),
                StackInfo {
                    clock: "realtime".into(),
                    state: STARTING.into(),
                    ..info("bb", 22)
                },
            ],
            stale: vec![Stale {
                stack: "c".into(),
                path: PathBuf::from("/tmp/maglev/c/supervisor.json"),
                why: "gone".into(),
            }],
        };
        let t = list_text(&l, 1062.5);
        let lines: Vec<&str> = t.lines().collect();
        assert_eq!(lines.len(), 3, "{t}");
        assert!(
            lines[0].starts_with("STACK") && lines[0].ends_with("UPTIME"),
            "{t}"
        );
        assert!(
            lines[1].starts_with("a ") && lines[1].contains("maglev-suspension (suspension)"),
            "{t}"
        );
        assert!(
            lines[1].contains("lockstep") && lines[1].ends_with("1 min 02 s"),
            "{t}"
        );
        assert!(
            lines[2].contains("realtime") && lines[2].contains(" 22 "),
            "{t}"
        );
        assert!(lines[2].ends_with("1 min 02 s (starting)"), "{t}");
        assert!(!t.contains("gone") && !t.contains(" c "), "{t}");
        // The columns line up.
        let at = |l: &str| {
            l.find("lockstep")
                .or(l.find("realtime"))
                .or(l.find("CLOCK"))
        };
        assert_eq!(at(lines[0]), at(lines[1]));
        assert_eq!(at(lines[1]), at(lines[2]));
        let v = list_json(&l, 1062.5);
        assert_eq!(v["stacks"][0]["name"], "a");
        assert_eq!(v["stacks"][0]["uptime_s"], 62.5);
        assert_eq!(v["stacks"][1]["pid"], 22);
        assert_eq!(v["stacks"][0]["state"], "running");
        assert_eq!(v["stacks"][1]["state"], "starting");
        assert_eq!(v["stale"][0]["why"], "gone");
        assert_eq!(list_text(&Listing::default(), 0.0), "no stack is running\n");
    }

    #[test]
    fn durations_read_at_a_glance() {
        for (s, t) in [
            (0.0, "0 s"),
            (59.9, "59 s"),
            (61.0, "1 min 01 s"),
            (3600.0, "1 h 00 min"),
            (90061.0, "1 d 01 h"),
            (f64::NAN, "0 s"),
            (-5.0, "0 s"),
        ] {
            assert_eq!(human_duration(s), t, "{s}");
        }
    }

    #[test]
    fn this_process_runs_and_a_pid_that_is_not_there_does_not() {
        let me = std::process::id();
        assert!(process_runs(me));
        assert!(start_ticks(me).is_some());
        // A test binary is not a supervisor.
        assert!(!supervisor_runs(me));
        assert!(!process_runs(u32::MAX));
        let i = StackInfo::here(&StackName::new("x").unwrap(), "r", "k", "c", "run");
        assert_eq!((i.pid, i.pid_start), (me, start_ticks(me)));
        assert!(check_alive(&i).is_err());
    }

    #[test]
    fn a_published_stack_starts_then_runs_and_its_guard_removes_it() {
        let stack = StackName::new(&format!("info{}", std::process::id())).unwrap();
        let guard = publish(&StackInfo::here(
            &stack,
            "r",
            "suspension",
            "lockstep",
            "run",
        ))
        .unwrap();
        assert_eq!(read_from(&path(&stack)).unwrap().state, STARTING);
        mark_running(&stack);
        let i = read_from(&path(&stack)).unwrap();
        assert!(i.is_running() && i.pid == std::process::id(), "{i:?}");
        // This test is no supervisor: not running, as far as `list` sees.
        assert_eq!(running(&stack), None);
        drop(guard);
        assert!(!path(&stack).exists());
        maglev_bus::clean(&stack).unwrap();
    }

    #[test]
    fn a_guard_removes_only_its_own_file() {
        let d = scratch("guard");
        let p = d.join(INFO_FILE);
        write_to(&p, &info("a", 1)).unwrap();
        drop(InfoGuard {
            path: p.clone(),
            pid: 1,
        });
        assert!(!p.exists());
        // Another supervisor took the name since: its file stays.
        write_to(&p, &info("a", 2)).unwrap();
        drop(InfoGuard {
            path: p.clone(),
            pid: 1,
        });
        assert!(p.exists());
        std::fs::remove_dir_all(&d).unwrap();
    }
}
