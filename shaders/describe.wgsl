// Steered binary descriptor (src/cpu/describe.rs) on the smoothed level: bit i = I(a_i) < I(b_i)
// with the host's pair table for the key point's orientation bin. One thread per descriptor word
// (32 tests), eight threads per key point; word j holds bits 32j..32j+31, bit i at i % 32.
// Reads src_w (the level's width), aux0 (first key point of this level), n_items (its count).

@group(0) @binding(0) var<uniform> P: ImageParams;
@group(0) @binding(1) var<storage, read> img: array<u32>;
@group(0) @binding(2) var<storage, read> kps: array<u32>;
@group(0) @binding(3) var<storage, read> bins: array<u32>;
// 30 bins × 256 pairs, one word each: bytes ax, ay, bx, by as i8 (src/features/pattern.rs).
@group(0) @binding(4) var<storage, read> pattern: array<u32>;
@group(0) @binding(5) var<storage, read_write> desc: array<u32>;

fn sbyte(w: u32, i: u32) -> i32 {
    // Sign-extends byte i of w.
    return bitcast<i32>(w << (24u - 8u * i)) >> 24u;
}

fn px(x: i32, y: i32) -> u32 {
    let j = u32(y) * P.src_w + u32(x);
    return byte_of(img[j / 4u], j);
}

@compute @workgroup_size(256)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let id = linear_id(gid, nwg);
    let k = id / 8u;
    let word = id % 8u;
    if (k < P.n_items) {
        let g = P.aux0 + k;
        let kp = kps[g];
        let x = i32(kp & 0xffffu);
        let y = i32(kp >> 16u);
        let base = bins[g] * 256u + word * 32u;
        var bits = 0u;
        for (var b = 0u; b < 32u; b++) {
            let t = pattern[base + b];
            if (px(x + sbyte(t, 0u), y + sbyte(t, 1u)) < px(x + sbyte(t, 2u), y + sbyte(t, 3u))) {
                bits |= 1u << b;
            }
        }
        desc[8u * g + word] = bits;
    }
}
