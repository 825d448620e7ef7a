//! The shipped scenarios (`scenarios/*.toml`: file name and `description`) for `windup scenarios`.

use std::path::Path;

fn main() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios");
    println!("cargo::rerun-if-changed={}", dir.display());
    let mut shipped = Vec::new();
    if let Ok(entries) = std::fs::read_dir(&dir) {
        for entry in entries.flatten() {
            let path = entry.path();
            if path.extension().is_some_and(|e| e == "toml") {
                let text = std::fs::read_to_string(&path).unwrap_or_default();
                // The top-level `description = "..."`, read without a TOML parser in the build.
                let description = text
                    .lines()
                    .take_while(|l| !l.trim_start().starts_with('['))
                    .find_map(|l| l.trim().strip_prefix("description"))
                    .and_then(|l| l.trim_start().strip_prefix('='))
                    .and_then(|l| l.trim().strip_prefix('"'))
                    .and_then(|l| l.split('"').next())
                    .unwrap_or("")
                    .to_string();
                let name = path.file_name().unwrap().to_string_lossy().into_owned();
                shipped.push((name, description));
            }
        }
    }
    shipped.sort();
    let body: String = shipped.iter().map(|(n, d)| format!("    ({n:?}, {d:?}),\n")).collect();
    let out = Path::new(&std::env::var("OUT_DIR").unwrap()).join("scenarios.rs");
    std::fs::write(out, format!("&[\n{body}]\n")).unwrap();
}
