// Shared by every stage: shaders/common.wgsl is concatenated in front of each shaders/<stage>.wgsl
// when the module is built (src/gpu/shaders.rs, build.rs), so a stage uses these names freely.
//
// Storage conventions (docs/GPU.md):
// - 8-bit planes are packed 4 pixels per u32, little endian: pixel i is byte i % 4 of word i / 4.
//   Rows are not padded, so a word may straddle two rows; every kernel maps a linear pixel index
//   back to (x, y) and a thread always owns whole output words (no two threads write one word).
// - 16-bit planes (scores, the smoothing pass) are packed 2 per u32 the same way.
// - Nothing is ever written past `n` pixels, and every read is bounds checked or clamped.

// The parameters of one image-stage dispatch. Keep in sync with src/gpu/params.rs (ImageParams):
// same field order, all u32, 64 bytes. Each stage documents which fields it reads.
struct ImageParams {
    src_w: u32,
    src_h: u32,
    dst_w: u32,
    dst_h: u32,
    // Offsets (in u32 words) into stage-specific buffers: resampling tables, key point ranges.
    aux0: u32,
    aux1: u32,
    // Circle test: τ, rule kind (0 = count, 1 = arc), N, border.
    threshold: u32,
    rule_kind: u32,
    rule_n: u32,
    border: u32,
    // Compaction: capacity of the candidate buffer and which counter to bump.
    capacity: u32,
    slot: u32,
    // Number of work items (pixels, key points) when it is not dst_w * dst_h.
    n_items: u32,
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
}

// The parameters of the compose stages. Keep in sync with src/gpu/params.rs (ComposeParams):
// same field order, 80 bytes.
struct ComposeParams {
    // Destination (RGB frame) -> source (thermal) homography, row major.
    h0: f32,
    h1: f32,
    h2: f32,
    h3: f32,
    h4: f32,
    h5: f32,
    h6: f32,
    h7: f32,
    h8: f32,
    src_w: u32,
    src_h: u32,
    dst_w: u32,
    dst_h: u32,
    alpha: f32,
    beta: f32,
    offset_w: f32,
    offset_2: f32,
    gamma: f32,
    _pad0: u32,
    _pad1: u32,
}

// The parameters of one dense-terms dispatch. Keep in sync with src/gpu/params.rs
// (DenseParams): same field order, 64 bytes. The f32 pairs are separate scalars so that the
// struct has no vec2 alignment padding.
struct DenseParams {
    src_w: u32,
    src_h: u32,
    dst_w: u32,
    dst_h: u32,
    src_cx: f32,
    src_cy: f32,
    src_r: f32,
    dst_cx: f32,
    dst_cy: f32,
    dst_r: f32,
    // Tiles per evaluation, first tile and first evaluation of this dispatch.
    tiles: u32,
    tile0: u32,
    eval0: u32,
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
}

// Byte `i % 4` of a packed word.
fn byte_of(w: u32, i: u32) -> u32 {
    return (w >> (8u * (i & 3u))) & 0xffu;
}

// Half-word `i % 2` of a packed word.
fn half_of(w: u32, i: u32) -> u32 {
    return (w >> (16u * (i & 1u))) & 0xffffu;
}

// The linear id of a thread in a 1-D kernel of 256-wide workgroups dispatched as a 2-D grid
// (the grid is 2-D only because one dimension may not exceed 65535 workgroups).
fn linear_id(gid: vec3<u32>, nwg: vec3<u32>) -> u32 {
    return gid.x + gid.y * nwg.x * 256u;
}

// BT.601 luma in integers; the same rule as src/cpu/gray.rs::luma.
fn luma(r: u32, g: u32, b: u32) -> u32 {
    return (77u * r + 150u * g + 29u * b + 128u) >> 8u;
}
