//! Ships every corpus spec in `loaders/` with the binary: one
//! `(name, text)` entry per `loaders/<name>.toml`, sorted by name, so a
//! seventh corpus is one more file there and no code.

use std::path::Path;

fn main() {
    // Read at run time: a build script compiled for one checkout may be run
    // for another that shares its target directory.
    let manifest = std::env::var("CARGO_MANIFEST_DIR").expect("cargo sets CARGO_MANIFEST_DIR");
    let loaders = Path::new(&manifest).join("../../loaders");
    println!("cargo:rerun-if-changed={}", loaders.display());
    let mut specs: Vec<(String, String)> = std::fs::read_dir(&loaders)
        .unwrap_or_else(|e| panic!("{}: {e}", loaders.display()))
        .map(|entry| entry.expect("a readable loaders/ entry").path())
        .filter(|path| path.extension().is_some_and(|e| e == "toml"))
        .map(|path| {
            let name = path
                .file_stem()
                .expect("a file name")
                .to_string_lossy()
                .into_owned();
            let path = path.canonicalize().expect("an existing spec file");
            (name, path.display().to_string())
        })
        .collect();
    specs.sort();
    let entries: String = specs
        .iter()
        .map(|(name, path)| format!("    ({name:?}, include_str!({path:?})),\n"))
        .collect();
    let out =
        Path::new(&std::env::var("OUT_DIR").expect("cargo sets OUT_DIR")).join("builtin_specs.rs");
    std::fs::write(&out, format!("&[\n{entries}]\n"))
        .unwrap_or_else(|e| panic!("{}: {e}", out.display()));
}
