// 3×3 non-maximum suppression (src/cpu/nms.rs) fused with candidate compaction.
//
// A pixel survives when its score s > 0 is strictly greater than its earlier raster neighbours and
// at least equal to its later ones; this is a property of the score map alone, so the *set* of
// survivors does not depend on thread order. Survivors are appended with atomicAdd into a
// buffer of `capacity` entries; the counter keeps counting past the capacity, so the host sees the
// exact total, detects overflow and re-runs the level with a larger buffer (docs/GPU.md). The
// *order* of the appended entries is whatever the atomics gave: the host sorts by the total order.
// Reads src_w, src_h, capacity, slot. One thread per pixel, 16×16 workgroups.

@group(0) @binding(0) var<uniform> P: ImageParams;
@group(0) @binding(1) var<storage, read> scores: array<u32>;
// Two words per candidate: score, then x | y << 16. Keep in sync with src/gpu/params.rs (GpuCandidate).
@group(0) @binding(2) var<storage, read_write> cands: array<u32>;
@group(0) @binding(3) var<storage, read_write> counts: array<atomic<u32>>;

fn score(x: u32, y: u32) -> u32 {
    let i = y * P.src_w + x;
    return half_of(scores[i / 2u], i);
}

@compute @workgroup_size(16, 16)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let x = gid.x;
    let y = gid.y;
    if (x < P.src_w && y < P.src_h) {
        let s = score(x, y);
        var keep = s > 0u;
        // Most pixels score 0: skipping their neighbourhood lets whole SIMD groups skip the loads.
        for (var dy = -1; keep && dy <= 1; dy++) {
            for (var dx = -1; dx <= 1; dx++) {
                let xx = i32(x) + dx;
                let yy = i32(y) + dy;
                let inside = xx >= 0 && yy >= 0 && xx < i32(P.src_w) && yy < i32(P.src_h);
                if (keep && inside && !(dx == 0 && dy == 0)) {
                    let q = score(u32(xx), u32(yy));
                    let before = dy < 0 || (dy == 0 && dx < 0);
                    if (q > s || (before && q == s)) {
                        keep = false;
                    }
                }
            }
        }
        if (keep) {
            let idx = atomicAdd(&counts[P.slot], 1u);
            if (idx < P.capacity) {
                cands[2u * idx] = s;
                cands[2u * idx + 1u] = x | (y << 16u);
            }
        }
    }
}
