//! Records which commit and cargo build profile the binaries come from, for `vln --version` and
//! every node's start-up line (a user must be able to tell which build roslaunch started).
use std::path::Path;
use std::process::Command;

fn main() {
    let repo = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let git = repo.join(".git");
    // A new commit or checkout changes these. Only paths that exist: cargo reruns a build script
    // whose watched path is missing at every build (a tree without packed-refs rebuilt this crate
    // and every crate above it at each cargo command). Outside git, the script itself.
    let watched: Vec<_> =
        ["HEAD", "refs/heads", "packed-refs"].iter().map(|w| git.join(w)).filter(|p| p.exists()).collect();
    if watched.is_empty() {
        println!("cargo:rerun-if-changed=build.rs");
    }
    for path in watched {
        println!("cargo:rerun-if-changed={}", path.display());
    }
    let commit = Command::new("git")
        .arg("-C")
        .arg(&repo)
        .args(["rev-parse", "--short=12", "HEAD"])
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_owned())
        .filter(|c| !c.is_empty())
        .unwrap_or_else(|| "unknown".to_owned());
    println!("cargo:rustc-env=VLN_GIT_COMMIT={commit}");
    let profile = std::env::var("PROFILE").unwrap_or_else(|_| "unknown".to_owned());
    println!("cargo:rustc-env=VLN_BUILD_PROFILE={profile}");
}
