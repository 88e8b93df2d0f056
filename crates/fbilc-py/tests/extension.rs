//! The extension module that `cargo test --workspace` builds, checked where
//! the Python tests will load it from (.ci/python-tests copies this file into
//! the package as `fbilc/_fbilc.abi3.so`).
//!
//! Python imports `fbilc._fbilc` by calling the exported `PyInit__fbilc`; a
//! renamed `#[pymodule]` or a lost `cdylib` would only show there as an
//! ImportError, so it is checked here first, without Python.

use std::path::PathBuf;

/// The cdylib Cargo wrote beside this test executable (`target/<profile>/deps`).
fn extension_module() -> PathBuf {
    let exe = std::env::current_exe().expect("the test executable's path");
    let deps = exe.parent().expect("the deps folder");
    let name = format!(
        "{}_fbilc{}",
        std::env::consts::DLL_PREFIX,
        std::env::consts::DLL_SUFFIX
    );
    deps.join(name)
}

#[test]
fn the_extension_module_is_built_and_exports_its_init_function() {
    let path = extension_module();
    let bytes = std::fs::read(&path)
        .unwrap_or_else(|e| panic!("the extension module {}: {e}", path.display()));
    // A shared object starts with its format's magic number...
    let magic: &[&[u8]] = &[b"\x7fELF", b"\xcf\xfa\xed\xfe", b"MZ"];
    assert!(
        magic.iter().any(|m| bytes.starts_with(m)),
        "{} is not a shared library",
        path.display()
    );
    // ...and names the init function in its dynamic symbol table.
    let symbol = b"PyInit__fbilc";
    assert!(
        bytes.windows(symbol.len()).any(|w| w == symbol),
        "{} does not export PyInit__fbilc",
        path.display()
    );
}
