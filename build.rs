//! Validates every WGSL stage with naga at build time, so a broken shader fails `cargo build` on
//! any machine, GPU or not. Each stage is checked as the runtime builds it: shaders/common.wgsl
//! followed by shaders/<stage>.wgsl (src/gpu/shaders.rs does the same concatenation).
use std::path::Path;

fn main() {
    let dir = Path::new("shaders");
    println!("cargo:rerun-if-changed=shaders");
    let common_path = dir.join("common.wgsl");
    let common = match std::fs::read_to_string(&common_path) {
        Ok(s) => s,
        Err(e) => panic!("{}: {e}", common_path.display()),
    };
    let mut stages: Vec<_> = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e == "wgsl") && *p != common_path)
        .collect();
    stages.sort();
    let mut failures = Vec::new();
    for path in &stages {
        println!("cargo:rerun-if-changed={}", path.display());
        let stage =
            std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let source = format!("{common}\n{stage}");
        let module = match naga::front::wgsl::parse_str(&source) {
            Ok(m) => m,
            Err(e) => {
                failures.push(e.emit_to_string_with_path(&source, &path.display().to_string()));
                continue;
            }
        };
        let mut validator = naga::valid::Validator::new(
            naga::valid::ValidationFlags::all(),
            naga::valid::Capabilities::empty(),
        );
        if let Err(e) = validator.validate(&module) {
            failures.push(e.emit_to_string_with_path(&source, &path.display().to_string()));
        }
    }
    if !failures.is_empty() {
        panic!(
            "WGSL validation failed (line numbers count the {} lines of shaders/common.wgsl \
             first):\n{}",
            common.lines().count() + 1,
            failures.join("\n")
        );
    }
}
