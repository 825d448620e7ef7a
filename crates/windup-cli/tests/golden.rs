//! Golden outputs: `windup reproduce` and every shipped scenario must write the same bytes as
//! when `tests/golden.txt` was last blessed, so that a refactor that changes behaviour cannot
//! pass unnoticed. After an intended change, rerun with `WINDUP_BLESS=1` and commit the file
//! together with the change that explains it.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// FNV-1a, 64 bit: enough to notice any changed byte.
fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, &b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
    })
}

fn windup(args: &[&str], out: &Path) {
    let o = Command::new(env!("CARGO_BIN_EXE_windup"))
        .args(args)
        .arg("--out")
        .arg(out)
        .arg("--no-figures")
        .output()
        .unwrap();
    assert!(o.status.success(), "{args:?}: {}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn reproduce_and_every_scenario_write_the_blessed_bytes() {
    let scratch = std::env::temp_dir().join(format!("windup-golden-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&scratch);
    let mut hashes = BTreeMap::new();
    let mut hash = |name: String, path: PathBuf| {
        let bytes = std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        hashes.insert(name, format!("{:016x}", fnv1a(&bytes)));
    };
    let rep = scratch.join("reproduce");
    windup(&["reproduce"], &rep);
    for f in ["rate-limit.csv", "position-limit.csv", "summary.json"] {
        hash(format!("reproduce/{f}"), rep.join(f));
    }
    let mut files: Vec<PathBuf> = std::fs::read_dir(root().join("scenarios"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    files.sort();
    for f in files {
        let stem = f.file_stem().unwrap().to_string_lossy().to_string();
        let out = scratch.join(&stem);
        windup(&["run", f.to_str().unwrap()], &out);
        let csv = std::fs::read_dir(&out)
            .unwrap()
            .map(|e| e.unwrap().path())
            .find(|p| p.extension().is_some_and(|x| x == "csv"))
            .unwrap();
        hash(format!("{stem}/{}", csv.file_name().unwrap().to_string_lossy()), csv);
        hash(format!("{stem}/summary.json"), out.join("summary.json"));
    }
    let text: String = hashes.iter().map(|(k, v)| format!("{k} {v}\n")).collect();
    let golden = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/golden.txt");
    if std::env::var_os("WINDUP_BLESS").is_some() {
        std::fs::write(&golden, &text).unwrap();
    }
    let blessed = std::fs::read_to_string(&golden).expect("tests/golden.txt (create it with WINDUP_BLESS=1)");
    let changed: Vec<&str> = text.lines().filter(|l| !blessed.lines().any(|b| b == *l)).collect();
    assert!(
        changed.is_empty() && blessed.lines().count() == text.lines().count(),
        "outputs changed (rerun with WINDUP_BLESS=1 if intended): {changed:?}"
    );
    let _ = std::fs::remove_dir_all(&scratch);
}
