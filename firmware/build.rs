//! memory.x where cortex-m-rt's link.x finds it, and the problem file the host wrote.
use std::path::PathBuf;

fn main() {
    let out = PathBuf::from(std::env::var_os("OUT_DIR").unwrap());
    std::fs::copy("memory.x", out.join("memory.x")).unwrap();
    println!("cargo:rustc-link-search={}", out.display());
    println!("cargo:rerun-if-changed=memory.x");
    println!("cargo:rerun-if-env-changed=WINDUP_PROBLEMS");
    if let Some(p) = std::env::var_os("WINDUP_PROBLEMS") {
        println!("cargo:rerun-if-changed={}", PathBuf::from(p).display());
    }
}
