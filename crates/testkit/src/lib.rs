//! Test helpers shared by every crate's tests: where the workspace and the
//! licensed samples in `../shared` are, loud skipping, and running a Python
//! oracle.
//!
//! A test that needs `../shared` or a Python module skips with a `SKIPPED`
//! line on stderr when it is absent, and fails instead when
//! `GESTADAPT_REQUIRE_SHARED=1` (as CI sets). `scripts/test` puts the
//! project's virtual environment first on `PATH`, so `python3` here is the
//! one with the oracles installed.

use std::path::{Path, PathBuf};
use std::process::Command;

/// True when `GESTADAPT_REQUIRE_SHARED=1`: a missing sample or module fails.
pub fn required() -> bool {
    std::env::var("GESTADAPT_REQUIRE_SHARED").is_ok_and(|v| v == "1")
}

/// Skips the calling test loudly (or fails it under `GESTADAPT_REQUIRE_SHARED=1`).
pub fn skip(test: &str, why: &str) {
    if required() {
        panic!("{test}: {why}, and GESTADAPT_REQUIRE_SHARED=1");
    }
    eprintln!("SKIPPED {test}: {why}");
}

/// The workspace's root directory (where `loaders/`, `scripts/` and `configs/` are).
pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// A file under `../shared` (or `$GESTADAPT_SHARED`), or `None` after a loud skip.
pub fn shared(test: &str, relative: &str) -> Option<PathBuf> {
    let base = std::env::var_os("GESTADAPT_SHARED")
        .map(PathBuf::from)
        .unwrap_or_else(|| root().join("../shared"));
    let path = base.join(relative);
    if path.exists() {
        Some(path)
    } else {
        skip(test, &format!("{} is absent", path.display()));
        None
    }
}

/// True when `python3` imports every module; otherwise a loud skip.
pub fn python_has(test: &str, modules: &[&str]) -> bool {
    let code = modules
        .iter()
        .map(|m| format!("import {m}"))
        .collect::<Vec<_>>()
        .join("; ");
    let ok = Command::new("python3")
        .args(["-c", &code])
        .output()
        .is_ok_and(|o| o.status.success());
    if !ok {
        skip(
            test,
            &format!("python3 cannot import {}", modules.join(", ")),
        );
    }
    ok
}

/// Runs a Python snippet with `sys.argv[1:] = args`; panics with its stderr if it fails.
pub fn python(code: &str, args: &[&Path]) -> String {
    let output = Command::new("python3")
        .arg("-c")
        .arg(code)
        .args(args)
        .output()
        .expect("python3 runs");
    assert!(
        output.status.success(),
        "python failed:\n{}",
        String::from_utf8_lossy(&output.stderr)
    );
    String::from_utf8(output.stdout).expect("python prints UTF-8")
}
