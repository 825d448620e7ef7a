//! The shared library's SONAME on Linux, so that programs bind to the ABI's major version
//! (`libwindup_c.so.0`) and `scripts/install-c` can install it beside its version links.

fn main() {
    if std::env::var("CARGO_CFG_TARGET_OS").as_deref() == Ok("linux") {
        let major = std::env::var("CARGO_PKG_VERSION_MAJOR").unwrap_or_else(|_| "0".into());
        println!("cargo:rustc-cdylib-link-arg=-Wl,-soname,libwindup_c.so.{major}");
        // The lean build (no std) takes malloc, free and abort from the C library: say so in
        // the shared library's NEEDED entries, as std's build does.
        if std::env::var_os("CARGO_FEATURE_STD").is_none() {
            println!("cargo:rustc-cdylib-link-arg=-lc");
        }
    }
}
