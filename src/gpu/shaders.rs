//! The WGSL sources, embedded at compile time. A module is shaders/common.wgsl followed by one
//! stage file, the same concatenation build.rs validates.

pub const COMMON: &str = include_str!("../../shaders/common.wgsl");

/// Every stage: (name, source without the common prelude).
pub const STAGES: &[(&str, &str)] = &[
    ("gray", include_str!("../../shaders/gray.wgsl")),
    ("resize", include_str!("../../shaders/resize.wgsl")),
    ("fast", include_str!("../../shaders/fast.wgsl")),
    ("nms", include_str!("../../shaders/nms.wgsl")),
    ("smooth", include_str!("../../shaders/smooth.wgsl")),
    ("orient", include_str!("../../shaders/orient.wgsl")),
    ("describe", include_str!("../../shaders/describe.wgsl")),
    ("warp", include_str!("../../shaders/warp.wgsl")),
    ("stats", include_str!("../../shaders/stats.wgsl")),
    ("blend", include_str!("../../shaders/blend.wgsl")),
    (
        "dense_terms",
        include_str!("../../shaders/dense_terms.wgsl"),
    ),
];

/// The full source of one stage module.
pub fn source(stage: &str) -> Option<String> {
    STAGES
        .iter()
        .find(|(n, _)| *n == stage)
        .map(|(_, s)| format!("{COMMON}\n{s}"))
}

/// Parses and validates one module with naga, as wgpu will.
pub fn validate(stage: &str) -> Result<naga::Module, String> {
    let src = source(stage).ok_or_else(|| format!("no shader stage '{stage}'"))?;
    let module = naga::front::wgsl::parse_str(&src)
        .map_err(|e| e.emit_to_string_with_path(&src, &format!("shaders/{stage}.wgsl")))?;
    naga::valid::Validator::new(
        naga::valid::ValidationFlags::all(),
        naga::valid::Capabilities::empty(),
    )
    .validate(&module)
    .map_err(|e| e.emit_to_string_with_path(&src, &format!("shaders/{stage}.wgsl")))?;
    Ok(module)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_shader_parses_and_validates() {
        for (name, _) in STAGES {
            if let Err(e) = validate(name) {
                panic!("{e}");
            }
        }
    }

    #[test]
    fn every_shader_file_is_listed() {
        let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/shaders");
        let mut files: Vec<String> = std::fs::read_dir(dir)
            .expect("shaders/ exists")
            .filter_map(|e| e.ok())
            .filter_map(|e| e.file_name().into_string().ok())
            .filter(|n| n.ends_with(".wgsl") && n != "common.wgsl")
            .map(|n| n.trim_end_matches(".wgsl").to_string())
            .collect();
        files.sort();
        let mut listed: Vec<String> = STAGES.iter().map(|(n, _)| n.to_string()).collect();
        listed.sort();
        assert_eq!(files, listed);
    }

    #[test]
    fn shared_struct_sizes_match_rust() {
        // The layouter gives the size WGSL assigns each struct; a field added on one side only
        // changes it.
        let module = validate("gray").expect("gray validates");
        let mut layouter = naga::proc::Layouter::default();
        layouter.update(module.to_ctx()).expect("layout");
        let size_of = |name: &str| {
            module
                .types
                .iter()
                .find(|(_, t)| t.name.as_deref() == Some(name))
                .map(|(h, _)| layouter[h].size as usize)
        };
        assert_eq!(
            size_of("ImageParams"),
            Some(std::mem::size_of::<super::super::params::ImageParams>())
        );
        assert_eq!(
            size_of("ComposeParams"),
            Some(std::mem::size_of::<super::super::params::ComposeParams>())
        );
        assert_eq!(
            size_of("DenseParams"),
            Some(std::mem::size_of::<super::super::params::DenseParams>())
        );
    }
}
