// RGB -> gray (src/cpu/gray.rs). One thread per output word: pixels 4i..4i+3 are the 12 bytes of
// input words 3i..3i+2, so every read is aligned and every write owns its word.
// Reads: dst_w, dst_h (the image size).

@group(0) @binding(0) var<uniform> P: ImageParams;
@group(0) @binding(1) var<storage, read> rgb: array<u32>;
@group(0) @binding(2) var<storage, read_write> gray: array<u32>;

@compute @workgroup_size(256)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = linear_id(gid, nwg);
    let n = P.dst_w * P.dst_h;
    if (i < (n + 3u) / 4u) {
        var w = array<u32, 3>(rgb[3u * i], rgb[3u * i + 1u], rgb[3u * i + 2u]);
        var out = 0u;
        for (var k = 0u; k < 4u; k++) {
            if (4u * i + k < n) {
                let j = 3u * k;
                let r = byte_of(w[j / 4u], j);
                let g = byte_of(w[(j + 1u) / 4u], j + 1u);
                let b = byte_of(w[(j + 2u) / 4u], j + 2u);
                out |= luma(r, g, b) << (8u * k);
            }
        }
        gray[i] = out;
    }
}
