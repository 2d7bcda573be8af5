//! Sets `SUPERVISOR_VERSION` for `supervisor --version`: the package's
//! version and, when this is built from a git checkout and `git` runs, the
//! commit (`0.1.0 (7d1b78b0c1d2)`; not whether the tree was clean, which
//! would mean running this again on every edit). Without git, or outside
//! a checkout, the version alone. Nothing here reaches the network.

use std::process::Command;

fn git(args: &[&str]) -> Option<String> {
    let out = Command::new("git")
        .args(args)
        .current_dir(manifest_dir())
        .output()
        .ok()?;
    let text = String::from_utf8(out.stdout).ok()?;
    let text = text.trim();
    (out.status.success() && !text.is_empty()).then(|| text.to_string())
}

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    println!("cargo:rerun-if-env-changed=SUPERVISOR_GIT_COMMIT");
    let version = std::env::var("CARGO_PKG_VERSION").unwrap_or_default();
    // A packager without the checkout may pass the commit in.
    let commit = std::env::var("SUPERVISOR_GIT_COMMIT")
        .ok()
        .filter(|c| !c.is_empty())
        .or_else(|| git(&["rev-parse", "--short=12", "HEAD"]));
    // Build again when HEAD moves: HEAD itself (a checkout), the branch it
    // names (a commit), and the packed refs. Only files that exist: one
    // that does not would rerun this on every build.
    for file in ["HEAD", "packed-refs"] {
        watch(git(&["rev-parse", "--git-path", file]));
    }
    if let Some(branch) = git(&["symbolic-ref", "-q", "HEAD"]) {
        watch(git(&["rev-parse", "--git-path", &branch]));
    }
    let full = match commit {
        Some(c) => format!("{version} ({c})"),
        None => version.to_string(),
    };
    println!("cargo:rustc-env=SUPERVISOR_VERSION={full}");
}

/// `rerun-if-changed` for a path `git rev-parse --git-path` gave (relative
/// to the manifest directory), when it exists.
fn watch(path: Option<String>) {
    let Some(p) = path else { return };
    let p = manifest_dir().join(p);
    if p.exists() {
        println!("cargo:rerun-if-changed={}", p.display());
    }
}

fn manifest_dir() -> std::path::PathBuf {
    std::env::var_os("CARGO_MANIFEST_DIR").map_or_else(|| ".".into(), Into::into)
}
