//! Embeds the git commit the binary is built from (`drillprobe --version`), `unknown` outside
//! a checkout.

use std::process::Command;

fn main() {
    let git = |args: &[&str]| {
        Command::new("git")
            .args(args)
            .output()
            .ok()
            .filter(|o| o.status.success())
            .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
    };
    let commit = git(&["rev-parse", "HEAD"]).unwrap_or_else(|| "unknown".into());
    println!(
        "cargo:rustc-env=DRILLPROBE_VERSION={} (commit {commit})",
        env!("CARGO_PKG_VERSION")
    );
    // rebuild when HEAD moves: HEAD itself (a checkout) and the ref it names (a commit), or
    // the packed refs where that ref is packed (a missing file would rebuild every time);
    // `--git-path` resolves both inside a worktree too
    if let Some(head) = git(&["rev-parse", "--git-path", "HEAD"]) {
        println!("cargo:rerun-if-changed={head}");
    }
    if let Some(r) = git(&["symbolic-ref", "-q", "HEAD"]) {
        let loose =
            git(&["rev-parse", "--git-path", &r]).filter(|p| std::path::Path::new(p).exists());
        if let Some(p) = loose.or_else(|| git(&["rev-parse", "--git-path", "packed-refs"])) {
            println!("cargo:rerun-if-changed={p}");
        }
    }
    println!("cargo:rerun-if-changed=src/build.rs");
}
