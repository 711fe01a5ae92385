// Separable 9-tap binomial smoothing (src/cpu/smooth.rs), exact in integers, edges clamped.
// - `horizontal`: unnormalised row sums (at most 255 * 256, a u16), two per output word.
// - `vertical`: column sums of those, rounded once: (Σ + 32768) >> 16, four pixels per word.
// Reads src_w, src_h (the level).

@group(0) @binding(0) var<uniform> P: ImageParams;
@group(0) @binding(1) var<storage, read> src: array<u32>;
@group(0) @binding(2) var<storage, read_write> dst: array<u32>;

fn kernel_tap(k: u32) -> u32 {
    // [1 8 28 56 70 56 28 8 1]; keep in sync with KERNEL in src/cpu/smooth.rs.
    var taps = array<u32, 9>(1u, 8u, 28u, 56u, 70u, 56u, 28u, 8u, 1u);
    return taps[k];
}

@compute @workgroup_size(256)
fn horizontal(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = linear_id(gid, nwg);
    let w = P.src_w;
    let n = w * P.src_h;
    if (i < (n + 1u) / 2u) {
        var out = 0u;
        for (var k = 0u; k < 2u; k++) {
            let p = 2u * i + k;
            if (p < n) {
                let x = i32(p % w);
                let row = p - u32(x);
                var s = 0u;
                for (var t = 0u; t < 9u; t++) {
                    let xi = u32(clamp(x + i32(t) - 4, 0, i32(w) - 1));
                    let j = row + xi;
                    s += kernel_tap(t) * byte_of(src[j / 4u], j);
                }
                out |= s << (16u * k);
            }
        }
        dst[i] = out;
    }
}

@compute @workgroup_size(256)
fn vertical(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = linear_id(gid, nwg);
    let w = P.src_w;
    let h = P.src_h;
    let n = w * h;
    if (i < (n + 3u) / 4u) {
        var out = 0u;
        for (var k = 0u; k < 4u; k++) {
            let p = 4u * i + k;
            if (p < n) {
                let x = p % w;
                let y = i32(p / w);
                var s = 0u;
                for (var t = 0u; t < 9u; t++) {
                    let yi = u32(clamp(y + i32(t) - 4, 0, i32(h) - 1));
                    let j = yi * w + x;
                    s += kernel_tap(t) * half_of(src[j / 2u], j);
                }
                out |= ((s + 32768u) >> 16u) << (8u * k);
            }
        }
        dst[i] = out;
    }
}
