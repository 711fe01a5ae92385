// Orientation bin from the intensity-centroid moments (src/cpu/orient.rs), exact in i32.
//
// One workgroup per key point, one thread per disk row (31 rows, thread 31 idles): each thread
// sums its row and adds (Σ dx·I, dy·Σ I) into workgroup atomics. Integer addition is associative
// and |m| < 2^21, so the sums do not depend on the order the atomics land in. Thread 0 then picks
// the bin: the argmax of m10·c_b + m01·s_b over the host's integer directions, lowest bin on ties.
// Reads src_w (the level's width), aux0 (first key point of this level), n_items (its count).

@group(0) @binding(0) var<uniform> P: ImageParams;
@group(0) @binding(1) var<storage, read> img: array<u32>;
// Key points packed x | y << 16 (level pixel grid).
@group(0) @binding(2) var<storage, read> kps: array<u32>;
// disk half-widths at 0..31, bin directions (c_b, s_b) at 32 + 2b; built by the host
// (src/cpu/orient.rs::disk_half_widths, bin_directions). Keep in sync with src/gpu/features.rs.
@group(0) @binding(3) var<storage, read> tables: array<i32>;
@group(0) @binding(4) var<storage, read_write> bins: array<u32>;

const RADIUS: i32 = 15;
const BINS: u32 = 30u;

var<workgroup> m10_acc: atomic<i32>;
var<workgroup> m01_acc: atomic<i32>;

@compute @workgroup_size(32)
fn main(
    @builtin(local_invocation_index) li: u32,
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
) {
    // Workgroup-uniform, so every thread of a group takes the same branches around the barriers.
    let k = wid.x + wid.y * nwg.x;
    let in_range = k < P.n_items;
    if (li == 0u) {
        atomicStore(&m10_acc, 0);
        atomicStore(&m01_acc, 0);
    }
    workgroupBarrier();
    if (in_range && li < u32(2 * RADIUS + 1)) {
        let kp = kps[P.aux0 + k];
        let x = i32(kp & 0xffffu);
        let y = i32(kp >> 16u);
        let dy = i32(li) - RADIUS;
        let u = tables[li];
        let row = u32(y + dy) * P.src_w;
        var m10 = 0;
        var sum = 0;
        for (var dx = -u; dx <= u; dx++) {
            let j = row + u32(x + dx);
            let v = i32(byte_of(img[j / 4u], j));
            m10 += dx * v;
            sum += v;
        }
        atomicAdd(&m10_acc, m10);
        atomicAdd(&m01_acc, dy * sum);
    }
    workgroupBarrier();
    if (in_range && li == 0u) {
        let m10 = atomicLoad(&m10_acc);
        let m01 = atomicLoad(&m01_acc);
        var best = 0u;
        var best_dot = m10 * tables[32] + m01 * tables[33];
        for (var b = 1u; b < BINS; b++) {
            let d = m10 * tables[32u + 2u * b] + m01 * tables[33u + 2u * b];
            if (d > best_dot) {
                best_dot = d;
                best = b;
            }
        }
        bins[P.aux0 + k] = best;
    }
}
