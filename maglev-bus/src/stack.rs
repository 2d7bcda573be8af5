//! A stack is one running set of the four processes. Its name isolates its
//! iceoryx2 resources (shared-memory prefix and root directory) from every
//! other stack, test and daemon on the machine.

use std::fmt;
use std::path::{Path, PathBuf};

use iceoryx2::config::Config;
use iceoryx2::node::{NodeCleanupFailure, NodeView};
use iceoryx2::prelude::*;

pub use crate::error::{StackNameError, MAX_STACK_NAME_LEN};

use crate::error::BusError;

/// Where iceoryx2 puts its shared-memory files on Linux.
pub const SHM_DIR: &str = "/dev/shm";

/// Parent of every stack's iceoryx2 root directory.
pub const ROOT_BASE: &str = "/tmp/maglev";

/// Where, under a stack's root, its iceoryx2 config file is: iceoryx2
/// 0.10 (and its `iox2` command line) reads `config/iceoryx2.toml` of the
/// working directory before the user's and the system's config, so `iox2`
/// run in the root sees the stack ([`StackName::iceoryx2_config_path`]).
pub const IOX2_CONFIG_FILE: &str = "config/iceoryx2.toml";

/// A validated stack name (1..=24 characters of `[A-Za-z0-9_-]`, not
/// starting with `-`).
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct StackName(String);

impl StackName {
    pub fn new(name: &str) -> Result<Self, StackNameError> {
        if name.is_empty() {
            return Err(StackNameError::Empty);
        }
        // A name such as `-x` reads as a flag on every command line.
        if name.starts_with('-') {
            return Err(StackNameError::LeadingDash(name.to_string()));
        }
        if let Some(bad) = name
            .chars()
            .find(|c| !(c.is_ascii_alphanumeric() || *c == '_' || *c == '-'))
        {
            return Err(StackNameError::InvalidChar {
                name: name.to_string(),
                bad,
            });
        }
        let len = name.len();
        if len > MAX_STACK_NAME_LEN {
            return Err(StackNameError::TooLong {
                name: name.to_string(),
                len,
            });
        }
        Ok(Self(name.to_string()))
    }

    pub fn as_str(&self) -> &str {
        &self.0
    }

    /// The iceoryx2 file prefix `mlv_<name>.`.
    ///
    /// It ends in `.` rather than `_` because `_` may occur in names: with
    /// `_`, stack `a`'s prefix `mlv_a_` would also match stack `a_b`'s files
    /// and `clean` of one would delete the other. `.` cannot occur in a name,
    /// is allowed in an iceoryx2 `FileName` (so is `-`), and makes the prefix
    /// unambiguous.
    pub fn prefix(&self) -> String {
        format!("mlv_{}.", self.0)
    }

    /// The iceoryx2 root directory `/tmp/maglev/<name>/`.
    pub fn root_path(&self) -> PathBuf {
        Path::new(ROOT_BASE).join(&self.0)
    }

    /// The stack's iceoryx2 config as a file, `<root>/config/iceoryx2.toml`
    /// (see [`IOX2_CONFIG_FILE`] and [`write_iceoryx2_config`]).
    pub fn iceoryx2_config_path(&self) -> PathBuf {
        self.root_path().join(IOX2_CONFIG_FILE)
    }

    /// An iceoryx2 config that confines every resource to this stack.
    pub fn iceoryx2_config(&self) -> Result<Config, BusError> {
        let mut cfg = Config::default();
        let root = format!("{ROOT_BASE}/{}/", self.0);
        let root = iceoryx2::prelude::Path::new(root.as_bytes()).map_err(|e| BusError::Config {
            what: "root path",
            detail: format!("{root:?}: {e:?}"),
        })?;
        cfg.global.set_root_path(&root);
        let prefix = self.prefix();
        cfg.global.prefix = FileName::new(prefix.as_bytes()).map_err(|e| BusError::Config {
            what: "prefix",
            detail: format!("{prefix:?}: {e:?}"),
        })?;
        Ok(cfg)
    }
}

impl fmt::Display for StackName {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::str::FromStr for StackName {
    type Err = StackNameError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::new(s)
    }
}

/// What of `stack` exists on disk: files in `/dev/shm` with its prefix, and
/// its root directory. Empty when the stack left nothing behind.
pub fn leftovers(stack: &StackName) -> Vec<PathBuf> {
    let mut found = shm_files(stack);
    let root = stack.root_path();
    if root.symlink_metadata().is_ok() {
        found.push(root);
    }
    found
}

/// Mode of [`ROOT_BASE`] when this creates it, as `/tmp`'s: every user
/// may add a stack to it, and only a stack's owner may remove or rename it.
const BASE_MODE: u32 = 0o1777;
/// Mode of a stack's root and of its directories: the owner's only.
const DIR_MODE: u32 = 0o700;
/// The directories iceoryx2 would create group-readable (0750, 0755) under
/// the root; made here first, owner-only, so they never are.
const SUBDIRS: [&str; 2] = ["nodes", "services"];

/// Creates `stack`'s root and the directories iceoryx2 puts in it, mode
/// 0700, before its first node: iceoryx2 0.10 creates them 0750 and 0755
/// (by `chmod` after `mkdir`, so the umask does not help), and keeps
/// existing ones as they are. [`ROOT_BASE`] is made 1777 if missing. A
/// root that is not a directory of this user's (a link, or another
/// user's) is refused: the stack's files would sit where another user
/// could reach them.
pub fn prepare_root(stack: &StackName) -> std::io::Result<()> {
    prepare_base()?;
    let root = stack.root_path();
    make_dir(&root, DIR_MODE)?;
    {
        use std::os::unix::fs::MetadataExt;
        let meta = root.symlink_metadata()?;
        // SAFETY: geteuid has no preconditions and cannot fail.
        let me = unsafe { libc::geteuid() };
        if !meta.is_dir() || meta.uid() != me {
            return Err(std::io::Error::new(
                std::io::ErrorKind::PermissionDenied,
                format!(
                    "{} is not a directory of this user's (uid {me}; it is {} of uid {})",
                    root.display(),
                    if meta.is_dir() {
                        "a directory"
                    } else {
                        "no directory"
                    },
                    meta.uid()
                ),
            ));
        }
    }
    for sub in SUBDIRS {
        make_dir(&root.join(sub), DIR_MODE)?;
    }
    Ok(())
}

/// Makes `path` with `mode` (by `chmod` after `mkdir`, so the umask does
/// not take bits off); an existing one is kept as it is.
fn make_dir(path: &Path, mode: u32) -> std::io::Result<()> {
    use std::os::unix::fs::{DirBuilderExt, PermissionsExt};
    match std::fs::DirBuilder::new().mode(mode).create(path) {
        Ok(()) => std::fs::set_permissions(path, std::fs::Permissions::from_mode(mode)),
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => Ok(()),
        Err(e) => Err(e),
    }
}

/// [`ROOT_BASE`], made 1777 if missing. An existing one must be a
/// directory, no link, owned by root or this user, and if others may
/// write to it, sticky (as `/tmp` is): otherwise another user could
/// remove or replace this user's stack files in it.
fn prepare_base() -> std::io::Result<()> {
    use std::os::unix::fs::MetadataExt;
    let base = Path::new(ROOT_BASE);
    make_dir(base, BASE_MODE)?;
    let meta = base.symlink_metadata()?;
    let me = euid();
    let sticky = meta.mode() & 0o1000 != 0;
    let others_write = meta.mode() & 0o022 != 0;
    if !meta.is_dir() || (meta.uid() != me && meta.uid() != 0) || (others_write && !sticky) {
        return Err(std::io::Error::new(
            std::io::ErrorKind::PermissionDenied,
            format!(
                "{ROOT_BASE} is {} of uid {}, mode {:o}: it must be a directory of root's or this user's (uid {me}), sticky where others may write (as /tmp is); remove it or ask its owner to",
                if meta.is_dir() { "a directory" } else { "no directory" },
                meta.uid(),
                meta.mode() & 0o7777
            ),
        ));
    }
    Ok(())
}

/// This process's effective uid.
fn euid() -> u32 {
    // SAFETY: geteuid has no preconditions and cannot fail.
    unsafe { libc::geteuid() }
}

/// Opens `path` for this user alone: created 0600 if missing, never
/// through a link, and refused unless it is a plain file of this user's
/// (an error that names its owner). Its mode is set to 0600 and, with
/// `truncate`, its content cut, only after those checks. For files beside
/// the stacks' roots, in [`ROOT_BASE`], that outlive a run: the daemon's
/// log and pid file.
pub fn open_private(path: &Path, truncate: bool) -> std::io::Result<std::fs::File> {
    use std::os::unix::fs::{OpenOptionsExt, PermissionsExt};
    if path.starts_with(ROOT_BASE) {
        prepare_base()?;
    }
    let file = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(false)
        .mode(0o600)
        .custom_flags(libc::O_NOFOLLOW | libc::O_CLOEXEC)
        .open(path)?;
    check_own_file(path, &file.metadata()?)?;
    file.set_permissions(std::fs::Permissions::from_mode(0o600))?;
    if truncate {
        file.set_len(0)?;
    }
    Ok(file)
}

/// Opens `path` to read it, never through a link, refused unless it is a
/// plain file of this user's: what [`open_private`] wrote.
pub fn read_private(path: &Path) -> std::io::Result<std::fs::File> {
    use std::os::unix::fs::OpenOptionsExt;
    let file = std::fs::OpenOptions::new()
        .read(true)
        .custom_flags(libc::O_NOFOLLOW | libc::O_CLOEXEC)
        .open(path)?;
    check_own_file(path, &file.metadata()?)?;
    Ok(file)
}

/// `Ok` if `meta` is a plain file of this user's; else an error naming
/// `path`, what it is and its owner.
fn check_own_file(path: &Path, meta: &std::fs::Metadata) -> std::io::Result<()> {
    use std::os::unix::fs::MetadataExt;
    let me = euid();
    if meta.is_file() && meta.uid() == me {
        return Ok(());
    }
    Err(std::io::Error::new(
        std::io::ErrorKind::PermissionDenied,
        format!(
            "{} is {} of uid {}, not a file of this user's (uid {me}); its owner may remove it",
            path.display(),
            if meta.is_file() {
                "a file"
            } else {
                "no plain file"
            },
            meta.uid()
        ),
    ))
}

/// The TOML text of `cfg` in the format iceoryx2 0.10 reads
/// (`Config::from_file`): the whole config serialized, as `iox2 config
/// generate` writes its default one, so the file cannot differ from what
/// the stack's processes are given in code.
pub fn iceoryx2_config_text(cfg: &Config) -> Result<String, BusError> {
    toml::to_string_pretty(cfg).map_err(|e| BusError::Config {
        what: "TOML text",
        detail: e.to_string(),
    })
}

/// Writes `stack`'s iceoryx2 config ([`StackName::iceoryx2_config`]) to
/// [`StackName::iceoryx2_config_path`] (mode 0600, in a directory of mode
/// 0700, replaced whole), so that iceoryx2's own tools find the stack:
/// `cd /tmp/maglev/<name> && iox2 node list`. It goes with the root when
/// the stack is cleaned. Returns the path.
pub fn write_iceoryx2_config(stack: &StackName) -> Result<PathBuf, BusError> {
    use std::os::unix::fs::DirBuilderExt;
    let text = iceoryx2_config_text(&stack.iceoryx2_config()?)?;
    let path = stack.iceoryx2_config_path();
    let failed = |source| BusError::ConfigFile {
        path: path.clone(),
        source,
    };
    prepare_root(stack).map_err(failed)?;
    if let Some(dir) = path.parent() {
        match std::fs::DirBuilder::new().mode(DIR_MODE).create(dir) {
            Ok(()) => {}
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {}
            Err(e) => return Err(failed(e)),
        }
    }
    write_private(&path, text.as_bytes()).map_err(failed)?;
    Ok(path.clone())
}

/// Writes `bytes` to `path` whole, mode 0600: into `path` with `.tmp`
/// added, then renamed over it, so a reader sees the old file or the new
/// one, never a part.
pub fn write_private(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    use std::io::Write;
    use std::os::unix::fs::OpenOptionsExt;
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".tmp");
    let tmp = PathBuf::from(tmp);
    let mut f = std::fs::OpenOptions::new()
        .write(true)
        .create(true)
        .truncate(true)
        .mode(0o600)
        .open(&tmp)?;
    f.write_all(bytes)?;
    std::fs::rename(&tmp, path)
}

/// Takes the group and other bits off every file and directory of `stack`
/// that this process owns: in `/dev/shm`, iceoryx2 0.10 makes its global
/// management segment `*.global_mgmt` 0666 (hard-coded "global access",
/// applied by `fchmod`, which no umask or config setting changes), and
/// under the root each node's directory 0750. Every process calls it once
/// its node exists ([`crate::BusNode::new`]), which covers what that node
/// created. Returns how many entries it changed. Symbolic links are left
/// alone; entries that vanish meanwhile are skipped.
pub fn make_private(stack: &StackName) -> std::io::Result<usize> {
    use std::os::unix::fs::{MetadataExt, PermissionsExt};
    // SAFETY: geteuid has no preconditions and cannot fail.
    let me = unsafe { libc::geteuid() };
    let mut changed = 0;
    let mut fix = |path: &Path, meta: &std::fs::Metadata| -> std::io::Result<()> {
        let mode = meta.mode() & 0o7777;
        if meta.uid() != me || meta.file_type().is_symlink() || mode & 0o077 == 0 {
            return Ok(());
        }
        match std::fs::set_permissions(path, std::fs::Permissions::from_mode(mode & !0o077)) {
            Ok(()) => {
                changed += 1;
                Ok(())
            }
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
            Err(e) => Err(e),
        }
    };
    for path in shm_files(stack) {
        if let Ok(meta) = path.symlink_metadata() {
            fix(&path, &meta)?;
        }
    }
    let mut dirs = vec![stack.root_path()];
    while let Some(dir) = dirs.pop() {
        let Ok(meta) = dir.symlink_metadata() else {
            continue;
        };
        fix(&dir, &meta)?;
        if !meta.is_dir() {
            continue;
        }
        let Ok(rd) = std::fs::read_dir(&dir) else {
            continue;
        };
        for entry in rd.filter_map(Result::ok) {
            match entry.metadata() {
                Ok(m) if m.is_dir() => dirs.push(entry.path()),
                Ok(m) => fix(&entry.path(), &m)?,
                Err(_) => {}
            }
        }
    }
    Ok(changed)
}

/// Whether `stack` has files here that this process may open: `Ok(false)`
/// when there are none (no such stack), [`BusError::AccessDenied`] naming
/// the first path refused (another user's stack). Only reads: it creates
/// nothing.
pub fn accessible(stack: &StackName) -> Result<bool, BusError> {
    use std::io::ErrorKind;
    use std::os::unix::fs::MetadataExt;
    let denied = |path: PathBuf, owner: Option<u32>| BusError::AccessDenied {
        stack: stack.to_string(),
        path,
        owner: owner.map(user_name),
    };
    let owner_of = |p: &Path| p.symlink_metadata().ok().map(|m| m.uid());
    let me = euid();
    // Another user's file or root under the name is theirs, root's view
    // included: stack names are per host, not per user, and removing it
    // would destroy their stack. A file put there to squat the name is
    // refused the same way, naming who put it there.
    let root = stack.root_path();
    let meta = match root.symlink_metadata() {
        Ok(m) => m,
        Err(e) if e.kind() == ErrorKind::PermissionDenied => {
            // The lookup in ROOT_BASE was refused: the stack's owner is
            // unknown, the base's is what refuses.
            return Err(denied(root, owner_of(Path::new(ROOT_BASE))));
        }
        Err(_) => {
            return shm_files(stack)
                .into_iter()
                .find_map(|file| {
                    let uid = owner_of(&file).filter(|uid| *uid != me)?;
                    Some(Err(denied(file, Some(uid))))
                })
                .unwrap_or(Ok(false))
        }
    };
    let owner = Some(meta.uid());
    if meta.uid() != me {
        return Err(denied(root, owner));
    }
    let mut dirs = vec![root.clone()];
    dirs.extend(SUBDIRS.iter().map(|d| root.join(d)));
    for dir in dirs.iter().filter(|d| d.is_dir()) {
        if let Err(e) = std::fs::read_dir(dir) {
            if e.kind() == ErrorKind::PermissionDenied {
                return Err(denied(dir.clone(), owner));
            }
        }
    }
    for file in shm_files(stack) {
        if let Some(uid) = owner_of(&file).filter(|uid| *uid != me) {
            return Err(denied(file, Some(uid)));
        }
        let opened = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .open(&file);
        if let Err(e) = opened {
            if e.kind() == ErrorKind::PermissionDenied {
                let owner = owner_of(&file);
                return Err(denied(file, owner));
            }
        }
    }
    Ok(true)
}

/// The name of user `uid` from /etc/passwd, else `uid N`.
fn user_name(uid: u32) -> String {
    let passwd = std::fs::read_to_string("/etc/passwd").unwrap_or_default();
    passwd
        .lines()
        .map(|l| l.split(':').collect::<Vec<_>>())
        .find(|f| f.get(2).and_then(|u| u.parse::<u32>().ok()) == Some(uid))
        .and_then(|f| f.first().map(|n| format!("{n} (uid {uid})")))
        .unwrap_or_else(|| format!("uid {uid}"))
}

/// Removes the stack's files when dropped: after a normal end, an error
/// or a panic of whoever holds it (declare it after the stack's processes
/// and nodes, so that it drops after them).
pub struct CleanOnDrop<'a>(pub &'a StackName);

impl Drop for CleanOnDrop<'_> {
    fn drop(&mut self) {
        let _ = clean(self.0);
    }
}

/// Removes every leftover of `stack` (see [`leftovers`]) and returns how many
/// of those entries it removed. Only call it when no process of the stack
/// runs: it pulls the shared memory from under live processes.
pub fn clean(stack: &StackName) -> std::io::Result<usize> {
    let mut removed = 0;
    for path in leftovers(stack) {
        let result = if path.is_dir() && !path.is_symlink() {
            std::fs::remove_dir_all(&path)
        } else {
            std::fs::remove_file(&path)
        };
        match result {
            Ok(()) => removed += 1,
            // Someone else removed it in the meantime: the goal is reached.
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) => return Err(e),
        }
    }
    Ok(removed)
}

/// How much of a stack is on disk: regular files, sockets and the like
/// (everything but directories) in `/dev/shm` and under its root, and the
/// directories of its root (the root itself included).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Footprint {
    /// Files in `/dev/shm` with the stack's prefix.
    pub shm_files: usize,
    /// Files under the stack's root, at any depth.
    pub root_files: usize,
    /// Directories under the stack's root, the root itself included.
    pub root_dirs: usize,
}

impl Footprint {
    /// Every file, in `/dev/shm` and under the root (directories aside).
    pub fn files(&self) -> usize {
        self.shm_files + self.root_files
    }

    pub fn is_empty(&self) -> bool {
        *self == Footprint::default()
    }

    /// What is in `self` and no longer in `after`.
    pub fn minus(&self, after: &Footprint) -> Footprint {
        Footprint {
            shm_files: self.shm_files.saturating_sub(after.shm_files),
            root_files: self.root_files.saturating_sub(after.root_files),
            root_dirs: self.root_dirs.saturating_sub(after.root_dirs),
        }
    }
}

impl fmt::Display for Footprint {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{} files ({} in {SHM_DIR}, {} under the root) and {} directories",
            self.files(),
            self.shm_files,
            self.root_files,
            self.root_dirs
        )
    }
}

/// Counts what of `stack` is on disk (see [`Footprint`]). What cannot be
/// read is not counted; symbolic links are counted, never followed.
pub fn footprint(stack: &StackName) -> Footprint {
    let mut fp = Footprint {
        shm_files: shm_files(stack).len(),
        ..Footprint::default()
    };
    let mut dirs = vec![stack.root_path()];
    let is_dir = |p: &Path| p.symlink_metadata().is_ok_and(|m| m.is_dir());
    if !is_dir(&dirs[0]) {
        fp.root_files = usize::from(dirs[0].symlink_metadata().is_ok());
        return fp;
    }
    while let Some(dir) = dirs.pop() {
        fp.root_dirs += 1;
        let Ok(rd) = std::fs::read_dir(&dir) else {
            continue;
        };
        for entry in rd.filter_map(Result::ok) {
            match entry.file_type() {
                Ok(t) if t.is_dir() => dirs.push(entry.path()),
                _ => fp.root_files += 1,
            }
        }
    }
    fp
}

/// The files in `/dev/shm` with `stack`'s prefix, sorted.
fn shm_files(stack: &StackName) -> Vec<PathBuf> {
    let prefix = stack.prefix();
    let mut found: Vec<PathBuf> = match std::fs::read_dir(SHM_DIR) {
        Ok(rd) => rd
            .filter_map(Result::ok)
            .filter(|e| e.file_name().to_string_lossy().starts_with(&prefix))
            .map(|e| e.path())
            .collect(),
        Err(_) => Vec::new(),
    };
    found.sort();
    found
}

/// What [`reclaim`] did.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Reclaimed {
    /// Dead nodes whose resources iceoryx2 removed.
    pub dead_nodes: usize,
    /// Dead nodes iceoryx2 could not clean (their files went with `clean`).
    pub dead_failed: usize,
    /// What was removed, by iceoryx2's dead-node clean-up and by `clean`
    /// together: what was on disk before less what is left.
    pub removed: Footprint,
}

/// Removes what dead nodes of a *running* stack hold (a monitor or a child
/// that was killed), so their ports free their slots; the living go on.
/// Returns how many dead nodes were cleaned. The supervisor calls it about
/// once a second.
pub fn remove_dead_nodes(stack: &StackName) -> Result<usize, BusError> {
    let cfg = stack.iceoryx2_config()?;
    let mut dead = Vec::new();
    Node::<ipc::Service>::list(&cfg, |state| {
        if let NodeState::Dead(view) = state {
            dead.push(view);
        }
        CallbackProgression::Continue
    })
    .map_err(|e| BusError::ListNodes {
        stack: stack.to_string(),
        detail: format!("{e:?}"),
    })?;
    let mut n = 0;
    for view in dead {
        if matches!(
            view.try_remove_stale_resources(),
            Ok(()) | Err(NodeCleanupFailure::ResourcesAlreadyCleanedUp)
        ) {
            n += 1;
        }
    }
    Ok(n)
}

/// The one supervisor of a stack name on this host: an exclusive `flock`
/// on `/tmp/maglev/<name>.lock` (mode 0600, no link followed), taken before
/// anything of the name is reclaimed and held for the run's life. The
/// kernel releases it whatever way the process ends, kill -9 included, so
/// a crashed supervisor never leaves its name locked. The file holds the
/// holder's pid, which a refused second run names.
#[derive(Debug)]
pub struct NameLock {
    /// The lock lives as long as this descriptor (and any copy of it a
    /// child inherited: [`NameLock::hand_to`]).
    file: std::fs::File,
    path: PathBuf,
    /// Whether dropping removes the file: not once a child holds the lock.
    unlink: bool,
}

/// The environment variable that gives a supervisor started by
/// [`NameLock::hand_to`] the descriptor of its name's lock.
pub const LOCK_FD_ENV: &str = "MAGLEV_NAME_LOCK_FD";

/// Whether this process has taken the lock its parent handed it.
static INHERITED_TAKEN: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

impl NameLock {
    /// Takes `stack`'s lock, or says who holds it
    /// ([`BusError::StackLocked`]); never waits.
    pub fn take(stack: &StackName) -> Result<NameLock, BusError> {
        use std::os::unix::fs::MetadataExt;
        let path = Path::new(ROOT_BASE).join(format!("{}.lock", stack.as_str()));
        let fail = |source: std::io::Error| BusError::Lock {
            stack: stack.to_string(),
            path: path.clone(),
            source,
        };
        // open_private below prepares the base; an inherited lock has one.
        if let Some(file) = inherited(&path) {
            return NameLock::holding(file, path.clone()).map_err(fail);
        }
        // A holder that unlinks its file on release can leave a waiter
        // locking a file no longer at the path: lock again until the path
        // names the file locked.
        loop {
            let mut file = open_private(&path, false).map_err(fail)?;
            let meta = file.metadata().map_err(fail)?;
            // SAFETY: flock on a descriptor this owns.
            if unsafe {
                libc::flock(
                    std::os::fd::AsRawFd::as_raw_fd(&file),
                    libc::LOCK_EX | libc::LOCK_NB,
                )
            } != 0
            {
                let e = std::io::Error::last_os_error();
                if e.raw_os_error() != Some(libc::EWOULDBLOCK) {
                    return Err(fail(e));
                }
                return Err(BusError::StackLocked {
                    stack: stack.to_string(),
                    pid: holder_of(&mut file),
                });
            }
            let same = std::fs::symlink_metadata(&path)
                .is_ok_and(|now| now.ino() == meta.ino() && now.dev() == meta.dev());
            if !same {
                continue;
            }
            return NameLock::holding(file, path.clone()).map_err(fail);
        }
    }

    /// The lock `file` (at `path`) this process holds, its pid written in.
    fn holding(file: std::fs::File, path: PathBuf) -> std::io::Result<NameLock> {
        let mut lock = NameLock {
            file,
            path,
            unlink: true,
        };
        lock.name_holder(std::process::id())?;
        Ok(lock)
    }

    /// Writes `pid` into the lock file: the holder a refused start names.
    /// One write of a fixed width at the start, so that a start refused
    /// meanwhile reads the old holder or the new one, never an empty or
    /// mixed file (it trims the padding).
    fn name_holder(&mut self, pid: u32) -> std::io::Result<()> {
        use std::os::unix::fs::FileExt;
        let text = format!("{pid:>10}");
        self.file.write_all_at(text.as_bytes(), 0)?;
        self.file.set_len(text.len() as u64)
    }

    /// Hands the lock to the supervisor `cmd` starts: the child inherits
    /// its descriptor (and so holds the lock from its first instruction),
    /// and its [`NameLock::take`] takes that one over ([`LOCK_FD_ENV`]).
    /// This process lets go of its own copy when the returned guard is
    /// dropped, without removing the file the child still locks. Between
    /// the two no third process can take the name: one owner throughout.
    pub fn hand_to(mut self, cmd: &mut std::process::Command) -> HandedLock {
        use std::os::fd::AsRawFd;
        use std::os::unix::process::CommandExt;
        let fd = self.file.as_raw_fd();
        cmd.env(LOCK_FD_ENV, fd.to_string());
        // SAFETY: fcntl is async-signal-safe; it changes only the child's
        // copy of the descriptor table, after fork.
        unsafe {
            cmd.pre_exec(move || {
                if libc::fcntl(fd, libc::F_SETFD, 0) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
                Ok(())
            });
        }
        self.unlink = false;
        HandedLock(self)
    }
}

/// The pid in a lock file another process holds. Its holder writes it
/// right after locking: an empty file is read again for up to 50 ms.
fn holder_of(file: &mut std::fs::File) -> Option<u32> {
    use std::os::unix::fs::FileExt;
    for _ in 0..10 {
        let mut buf = [0u8; 16];
        let n = file.read_at(&mut buf, 0).ok()?;
        let text = String::from_utf8_lossy(&buf[..n]);
        if let Ok(pid) = text.trim().parse() {
            return Some(pid);
        }
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    None
}

/// A [`NameLock`] handed to a child ([`NameLock::hand_to`]): dropping it
/// closes this process's descriptor only.
#[derive(Debug)]
pub struct HandedLock(NameLock);

impl HandedLock {
    /// Writes the child's `pid` into the lock file, so that a start
    /// refused from now on names the supervisor that runs the stack.
    pub fn held_by(&mut self, pid: u32) -> std::io::Result<()> {
        self.0.name_holder(pid)
    }

    /// Takes the lock back (the child failed to start): dropping it then
    /// removes the file as a [`NameLock`] does.
    pub fn take_back(mut self) -> NameLock {
        self.0.unlink = true;
        self.0
    }
}

/// The lock file `path`'s descriptor this process inherited from the
/// supervisor that started it ([`NameLock::hand_to`]), once: only if
/// [`LOCK_FD_ENV`] names a descriptor that is the file now at `path`.
fn inherited(path: &Path) -> Option<std::fs::File> {
    use std::os::fd::FromRawFd;
    use std::os::unix::fs::MetadataExt;
    let fd: libc::c_int = std::env::var(LOCK_FD_ENV).ok()?.parse().ok()?;
    let at_path = std::fs::symlink_metadata(path).ok()?;
    // SAFETY: fstat writes into the struct given; a bad descriptor fails.
    let mut st: libc::stat = unsafe { std::mem::zeroed() };
    if fd < 3 || unsafe { libc::fstat(fd, &mut st) } != 0 {
        return None;
    }
    if st.st_dev != at_path.dev() || st.st_ino != at_path.ino() {
        return None;
    }
    if INHERITED_TAKEN.swap(true, std::sync::atomic::Ordering::SeqCst) {
        return None;
    }
    // SAFETY: the descriptor is open (fstat succeeded), is the lock file,
    // and is taken over once in this process (the flag above).
    unsafe {
        libc::fcntl(fd, libc::F_SETFD, libc::FD_CLOEXEC);
        Some(std::fs::File::from_raw_fd(fd))
    }
}

impl Drop for NameLock {
    /// Removes the file while still holding it; the lock goes with the
    /// file's descriptor right after: a name leaves nothing behind.
    fn drop(&mut self) {
        if self.unlink {
            let _ = std::fs::remove_file(&self.path);
        }
    }
}

/// Takes `stack`'s name ([`NameLock`]) and then reclaims it ([`reclaim`]):
/// what every process that starts or cleans a stack does first, so that
/// nothing of a running stack is ever removed. Hold the lock until the
/// stack's files are gone.
pub fn claim(stack: &StackName) -> Result<(NameLock, Reclaimed), BusError> {
    let lock = NameLock::take(stack)?;
    Ok((lock, reclaim(stack)?))
}

/// Prepares `stack` for a fresh start: iceoryx2 first removes the resources
/// of dead nodes (crashed processes), then `clean` removes whatever is still
/// on disk (orphaned services, the global management segment).
///
/// Fails with [`BusError::StackInUse`] when a live node of the stack exists,
/// because cleaning would break that running stack. Call it only from the
/// process that starts a stack (the supervisor), before creating any node,
/// and there through [`claim`], under the name's lock.
pub fn reclaim(stack: &StackName) -> Result<Reclaimed, BusError> {
    let mut out = Reclaimed::default();
    accessible(stack)?;
    let before = footprint(stack);
    let root_exists = stack.root_path().exists();
    if root_exists {
        let cfg = stack.iceoryx2_config()?;
        let mut alive = Vec::new();
        let mut dead = Vec::new();
        let listed = Node::<ipc::Service>::list(&cfg, |state| {
            match state {
                NodeState::Alive(view) => alive.push(node_label(view.details(), view.id())),
                NodeState::Dead(view) => dead.push(view),
                // Inaccessible/Undefined: leftovers of something broken or of
                // another user; `clean` decides below.
                NodeState::Inaccessible(_) | NodeState::Undefined(_) => {}
            }
            CallbackProgression::Continue
        });
        if let Err(e) = listed {
            return Err(BusError::ListNodes {
                stack: stack.to_string(),
                detail: format!("{e:?}"),
            });
        }
        if !alive.is_empty() {
            return Err(BusError::StackInUse {
                stack: stack.to_string(),
                alive,
            });
        }
        for view in dead {
            match view.try_remove_stale_resources() {
                Ok(()) | Err(NodeCleanupFailure::ResourcesAlreadyCleanedUp) => out.dead_nodes += 1,
                Err(_) => out.dead_failed += 1,
            }
        }
    }
    clean(stack).map_err(|source| BusError::Cleanup {
        stack: stack.to_string(),
        source,
    })?;
    out.removed = before.minus(&footprint(stack));
    Ok(out)
}

fn node_label(details: &Option<iceoryx2::node::NodeDetails>, id: &impl fmt::Debug) -> String {
    match details {
        Some(d) => format!("{} (pid {})", d.name(), d.process_id().value()),
        None => format!("{id:?}"),
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn a_private_file_is_this_users_plain_file_and_no_link() {
        use std::os::unix::fs::PermissionsExt;
        let dir = std::env::temp_dir().join(format!("maglev-private-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("f.log");
        std::fs::write(&path, b"old").unwrap();
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o644)).unwrap();
        drop(open_private(&path, true).unwrap());
        let meta = std::fs::metadata(&path).unwrap();
        assert_eq!((meta.len(), meta.permissions().mode() & 0o777), (0, 0o600));
        let link = dir.join("link.log");
        std::os::unix::fs::symlink(&path, &link).unwrap();
        assert!(open_private(&link, true).is_err(), "followed a link");
        assert!(read_private(&link).is_err(), "read through a link");
        let sub = dir.join("sub");
        std::fs::create_dir_all(&sub).unwrap();
        assert!(open_private(&sub, false).is_err(), "opened a directory");
        let e = read_private(&sub).unwrap_err();
        assert!(e.to_string().contains("no plain file"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    use super::*;

    #[test]
    fn accepts_valid_names() {
        for n in ["a", "rig1", "my-stack_2", "ABCDEFGHIJKLMNOPQRSTUVWX"] {
            let s = StackName::new(n).unwrap();
            assert_eq!(s.as_str(), n);
        }
    }

    #[test]
    fn rejects_invalid_names() {
        assert_eq!(StackName::new(""), Err(StackNameError::Empty));
        assert!(matches!(
            StackName::new("ABCDEFGHIJKLMNOPQRSTUVWXY"),
            Err(StackNameError::TooLong { len: 25, .. })
        ));
        assert!(matches!(
            StackName::new("a.b"),
            Err(StackNameError::InvalidChar { bad: '.', .. })
        ));
        assert!(matches!(
            StackName::new("a/b"),
            Err(StackNameError::InvalidChar { bad: '/', .. })
        ));
        assert!(matches!(
            StackName::new("é"),
            Err(StackNameError::InvalidChar { bad: 'é', .. })
        ));
    }

    #[test]
    fn prefix_and_root_are_per_stack() {
        let s = StackName::new("rig-1_a").unwrap();
        assert_eq!(s.prefix(), "mlv_rig-1_a.");
        assert_eq!(s.root_path(), PathBuf::from("/tmp/maglev/rig-1_a"));
        // No stack's prefix is a prefix of another stack's prefix.
        let a = StackName::new("a").unwrap();
        let ab = StackName::new("a_b").unwrap();
        assert!(!ab.prefix().starts_with(&a.prefix()));
    }

    #[test]
    fn config_carries_prefix_and_root() {
        let s = StackName::new("cfg-test").unwrap();
        let cfg = s.iceoryx2_config().unwrap();
        assert_eq!(cfg.global.prefix.as_str(), "mlv_cfg-test.");
        assert_eq!(cfg.global.root_path().to_string(), "/tmp/maglev/cfg-test/");
    }

    #[test]
    fn the_config_file_reads_back_as_the_stacks_config() {
        use iceoryx2::prelude::FilePath;
        let s = StackName::new(&format!("cf{}", std::process::id())).unwrap();
        let path = write_iceoryx2_config(&s).unwrap();
        assert_eq!(
            path,
            PathBuf::from(format!("/tmp/maglev/{s}/config/iceoryx2.toml"))
        );
        let file = FilePath::new(path.to_str().unwrap().as_bytes()).unwrap();
        let read = Config::from_file(&file).unwrap();
        let want = s.iceoryx2_config().unwrap();
        assert_eq!(
            read.global.prefix.as_str(),
            "mlv_cf".to_string() + &std::process::id().to_string() + "."
        );
        assert_eq!(read, want);
        // Not the default config: what makes a differing file fail above.
        assert_ne!(read, Config::default());
        use std::os::unix::fs::MetadataExt;
        let mode = |p: &Path| p.symlink_metadata().unwrap().mode() & 0o7777;
        assert_eq!((mode(&path), mode(path.parent().unwrap())), (0o600, 0o700));
        // Written again over itself (a restarted supervisor): the same.
        write_iceoryx2_config(&s).unwrap();
        assert_eq!(Config::from_file(&file).unwrap(), want);
        clean(&s).unwrap();
        assert!(leftovers(&s).is_empty());
    }

    #[test]
    fn footprint_counts_every_file_and_directory_and_reclaim_reports_them() {
        let s = StackName::new(&format!("fp{}", std::process::id())).unwrap();
        let root = s.root_path();
        std::fs::create_dir_all(root.join("nodes/1")).unwrap();
        std::fs::create_dir_all(root.join("services")).unwrap();
        for f in [
            "a.event",
            "nodes/x.node_monitor",
            "nodes/1/t.port_tag",
            "nodes/1/u",
        ] {
            std::fs::write(root.join(f), b"").unwrap();
        }
        for f in ["x.data", "y.global_mgmt"] {
            std::fs::write(format!("{SHM_DIR}/{}{f}", s.prefix()), b"").unwrap();
        }
        let want = Footprint {
            shm_files: 2,
            root_files: 4,
            root_dirs: 4,
        };
        assert_eq!(footprint(&s), want);
        assert_eq!(want.files(), 6);
        let r = reclaim(&s).unwrap();
        assert_eq!(r.removed, want, "{r:?}");
        assert!(footprint(&s).is_empty());
        assert_eq!(reclaim(&s).unwrap().removed, Footprint::default());
    }

    #[test]
    fn prepare_root_and_make_private_leave_no_group_or_other_bits() {
        use std::os::unix::fs::{MetadataExt, PermissionsExt};
        let s = StackName::new(&format!("pv{}", std::process::id())).unwrap();
        prepare_root(&s).unwrap();
        let mode = |p: &Path| p.symlink_metadata().unwrap().mode() & 0o7777;
        let root = s.root_path();
        for d in [root.clone(), root.join("nodes"), root.join("services")] {
            assert_eq!(mode(&d), 0o700, "{}", d.display());
        }
        // What iceoryx2 makes: a 0666 segment, a 0750 node directory.
        let shm = PathBuf::from(format!("{SHM_DIR}/{}g.global_mgmt", s.prefix()));
        std::fs::write(&shm, b"").unwrap();
        std::fs::set_permissions(&shm, std::fs::Permissions::from_mode(0o666)).unwrap();
        let node = root.join("nodes/7");
        std::fs::create_dir(&node).unwrap();
        std::fs::set_permissions(&node, std::fs::Permissions::from_mode(0o750)).unwrap();
        let tag = node.join("t.port_tag");
        std::fs::write(&tag, b"").unwrap();
        std::fs::set_permissions(&tag, std::fs::Permissions::from_mode(0o440)).unwrap();
        assert_eq!(make_private(&s).unwrap(), 3);
        assert_eq!((mode(&shm), mode(&node), mode(&tag)), (0o600, 0o700, 0o400));
        assert_eq!(make_private(&s).unwrap(), 0);
        assert!(accessible(&s).unwrap());
        clean(&s).unwrap();
        assert!(!accessible(&s).unwrap());
    }

    /// A second holder is refused with the first one's pid, the lock is
    /// free again once dropped, and it leaves no file; a link at its path
    /// is refused, not followed.
    #[test]
    fn a_name_has_one_holder_and_its_lock_leaves_nothing() {
        let s = StackName::new(&format!("lk{}", std::process::id())).unwrap();
        let path = Path::new(ROOT_BASE).join(format!("{}.lock", s.as_str()));
        let first = NameLock::take(&s).unwrap();
        assert_eq!(
            std::fs::read_to_string(&path).unwrap().trim(),
            std::process::id().to_string()
        );
        match NameLock::take(&s) {
            Err(BusError::StackLocked { pid, .. }) => assert_eq!(pid, Some(std::process::id())),
            other => panic!("a second holder was not refused: {other:?}"),
        }
        drop(first);
        assert!(!path.exists(), "the lock file is left behind");
        drop(NameLock::take(&s).unwrap());

        std::os::unix::fs::symlink("/tmp/elsewhere", &path).unwrap();
        let e = NameLock::take(&s).unwrap_err();
        std::fs::remove_file(&path).unwrap();
        assert!(matches!(e, BusError::Lock { .. }), "{e}");
        assert!(e.to_string().contains(".lock"), "{e}");
    }

    #[test]
    fn clean_removes_only_this_stack() {
        let pid = std::process::id();
        let a = StackName::new(&format!("cl{pid}")).unwrap();
        let ab = StackName::new(&format!("cl{pid}_b")).unwrap();
        let fa = PathBuf::from(format!("{SHM_DIR}/{}x", a.prefix()));
        let fab = PathBuf::from(format!("{SHM_DIR}/{}x", ab.prefix()));
        std::fs::write(&fa, b"").unwrap();
        std::fs::write(&fab, b"").unwrap();
        std::fs::create_dir_all(a.root_path().join("sub")).unwrap();

        assert_eq!(leftovers(&a), vec![fa.clone(), a.root_path()]);
        assert_eq!(clean(&a).unwrap(), 2);
        assert!(leftovers(&a).is_empty());
        assert!(fab.exists(), "cleaning stack a must not touch stack a_b");
        assert_eq!(clean(&ab).unwrap(), 1);
        assert!(!fab.exists());
    }
}
