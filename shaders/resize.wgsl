// Pyramid resampling (src/cpu/resize.rs), two entry points:
// - `bilinear`: fixed-point bilinear through the host-built axis tables. Table entry = (index << 8)
//   | frac, x entries at aux0 + x, y entries at aux1 + y. Integer only, so it is bit-exact.
// - `halve`: 2×2 box average, rounding half up; the odd last row/column is dropped.
// Both: one thread per output word (4 destination pixels). Reads src_w, src_h, dst_w, dst_h.

@group(0) @binding(0) var<uniform> P: ImageParams;
@group(0) @binding(1) var<storage, read> src: array<u32>;
@group(0) @binding(2) var<storage, read> tables: array<u32>;
@group(0) @binding(3) var<storage, read_write> dst: array<u32>;

fn src_px(x: u32, y: u32) -> u32 {
    let i = y * P.src_w + x;
    return byte_of(src[i / 4u], i);
}

@compute @workgroup_size(256)
fn bilinear(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = linear_id(gid, nwg);
    let n = P.dst_w * P.dst_h;
    if (i < (n + 3u) / 4u) {
        var out = 0u;
        for (var k = 0u; k < 4u; k++) {
            let p = 4u * i + k;
            if (p < n) {
                let x = p % P.dst_w;
                let y = p / P.dst_w;
                let tx = tables[P.aux0 + x];
                let ty = tables[P.aux1 + y];
                let x0 = tx >> 8u;
                let y0 = ty >> 8u;
                let fx = tx & 0xffu;
                let fy = ty & 0xffu;
                let x1 = min(x0 + 1u, P.src_w - 1u);
                let y1 = min(y0 + 1u, P.src_h - 1u);
                let top = src_px(x0, y0) * (256u - fx) + src_px(x1, y0) * fx;
                let bot = src_px(x0, y1) * (256u - fx) + src_px(x1, y1) * fx;
                let v = (top * (256u - fy) + bot * fy + 32768u) >> 16u;
                out |= v << (8u * k);
            }
        }
        dst[i] = out;
    }
}

@compute @workgroup_size(256)
fn halve(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let i = linear_id(gid, nwg);
    let n = P.dst_w * P.dst_h;
    if (i < (n + 3u) / 4u) {
        var out = 0u;
        for (var k = 0u; k < 4u; k++) {
            let p = 4u * i + k;
            if (p < n) {
                let x = 2u * (p % P.dst_w);
                let y = 2u * (p / P.dst_w);
                let s = src_px(x, y) + src_px(x + 1u, y) + src_px(x, y + 1u) + src_px(x + 1u, y + 1u);
                out |= ((s + 2u) >> 2u) << (8u * k);
            }
        }
        dst[i] = out;
    }
}
