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
    let root = stack.root_path();
    if root.symlink_metadata().is_ok() {
        found.push(root);
    }
    found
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

/// What [`reclaim`] did.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Reclaimed {
    /// Dead nodes whose resources iceoryx2 removed.
    pub dead_nodes: usize,
    /// Dead nodes iceoryx2 could not clean (their files went with `clean`).
    pub dead_failed: usize,
    /// Entries `clean` removed after the iceoryx2 cleanup.
    pub files: usize,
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

/// Prepares `stack` for a fresh start: iceoryx2 first removes the resources
/// of dead nodes (crashed processes), then `clean` removes whatever is still
/// on disk (orphaned services, the global management segment).
///
/// Fails with [`BusError::StackInUse`] when a live node of the stack exists,
/// because cleaning would break that running stack. Call it only from the
/// process that starts a stack (the supervisor), before creating any node.
pub fn reclaim(stack: &StackName) -> Result<Reclaimed, BusError> {
    let mut out = Reclaimed::default();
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
    out.files = clean(stack).map_err(|source| BusError::Cleanup {
        stack: stack.to_string(),
        source,
    })?;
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
