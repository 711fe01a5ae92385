#![allow(dead_code)]
use std::path::PathBuf;

pub fn photos() -> Vec<PathBuf> {
    let dir = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/photos"));
    let mut v: Vec<PathBuf> = std::fs::read_dir(&dir)
        .expect("tests/data/photos")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e == "png"))
        .collect();
    v.sort();
    v
}

pub fn shared_data(rel: &str) -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/data")).join(rel)
}

pub fn bin() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_irfuse"))
}

/// `irfuse ARGS --backend cpu --no-metrics --report R` (ARGS: the subcommand and its inputs and
/// outputs): the exit code, the report as JSON (null when none was written) and the stderr.
pub fn fuse(args: &[&str]) -> (i32, serde_json::Value, String) {
    let dir = tempfile::tempdir().unwrap();
    let report = dir.path().join("r.json");
    let out = std::process::Command::new(bin())
        .args(args)
        .args(["--backend", "cpu", "--no-metrics", "--report"])
        .arg(&report)
        .output()
        .unwrap();
    let rep = std::fs::read_to_string(&report)
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok())
        .unwrap_or(serde_json::Value::Null);
    (
        out.status.code().unwrap_or(-1),
        rep,
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

pub mod rig_flight;
pub mod synth;
