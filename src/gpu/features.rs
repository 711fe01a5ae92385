//! `features()` on the GPU: the same `Features` as `crate::features::detect_and_describe`.
//!
//! Submission 1 (detection): upload the frame, reduce it to the working image and resample the
//! pyramid, then per level the circle test, suppression + compaction and smoothing; read back the
//! per-level survivor counts and compacted candidates. A level whose count exceeds its capacity
//! is re-run with the exact count as capacity (its score map is still resident).
//! Host: selection with `features::select` (budgets, grid, the total order).
//! Submission 2 (description): per level, orientation bins then descriptors of the chosen points;
//! read back bins and descriptors only.
//!
//! The three phases (submit detection; wait, select, submit description; wait, assemble) are
//! separate steps so that [`detect_and_describe_many`] can keep several frames in flight from
//! one thread: the GPU works on one frame while the host selects or assembles another.
use super::batch::{Batch, InFlight};
use super::plan::{packed_tables, plan, PyramidPlan, Reduce};
use super::stages::{
    check_size, decode_candidates, decode_descriptors, rec_bilinear, rec_describe, rec_fast,
    rec_halve, rec_nms, rec_orient, rec_smooth, scratch, upload, words16, words8,
};
use super::Gpu;
use crate::features::select::{level_budgets, order_key, select_level, LevelCandidate};
use crate::features::{DetectorOptions, Features, Keypoint, BORDER};
use crate::image::Gray8;
use crate::{Error, Result};

/// Default candidate capacity of a level. Survivors of the tie rule are never 8-adjacent, so a
/// level holds at most ceil(w/2)·ceil(h/2) of them; real images have far fewer, and the buffer is
/// read back whole, so the default is a small fraction with the overflow rule behind it.
pub fn default_capacity(w: usize, h: usize) -> usize {
    let bound = w.div_ceil(2) * h.div_ceil(2);
    bound.min(4096 + w * h / 64)
}

/// Whether the circle test can pass anywhere on a level (score_map's interior is non-empty).
fn has_interior(w: usize, h: usize) -> bool {
    w > 2 * BORDER && h > 2 * BORDER
}

/// `crate::features::detect_and_describe` on the GPU.
pub fn detect_and_describe(g: &Gpu, img: &Gray8, opts: &DetectorOptions) -> Result<Features> {
    match start(g, img, None, opts)? {
        Started::Done(f) => Ok(f),
        Started::Detecting(d) => d.select_and_describe()?.finish(),
    }
}

/// Frames kept in flight by [`detect_and_describe_many`]: frame k's detection is submitted while
/// frame k−1 is selected and described and frame k−2 is assembled.
const DEPTH: usize = 3;

/// [`detect_and_describe`] of each image, software-pipelined from the calling thread: at most
/// [`DEPTH`] frames are in flight at once, each in a different phase, so the GPU queue always
/// holds the next frame's work while the host does the previous one's selection. Results are
/// those of one call per image, in order (each frame's buffers are its own).
pub fn detect_and_describe_many(
    g: &Gpu,
    imgs: &[&Gray8],
    opts: &DetectorOptions,
) -> Vec<Result<Features>> {
    let on: Vec<(&Gray8, Option<&wgpu::Buffer>)> = imgs.iter().map(|&i| (i, None)).collect();
    detect_and_describe_many_on(g, &on, opts)
}

/// [`detect_and_describe_many`] where an image may already be on the device: `Some(buffer)`
/// holds its bytes in the layout [`upload`] writes (a device frame's gray frame), read in place
/// and never returned to the pool here (its owner releases it).
pub fn detect_and_describe_many_on(
    g: &Gpu,
    imgs: &[(&Gray8, Option<&wgpu::Buffer>)],
    opts: &DetectorOptions,
) -> Vec<Result<Features>> {
    let n = imgs.len();
    let mut out: Vec<Option<Result<Features>>> = (0..n).map(|_| None).collect();
    let mut detecting: Vec<Option<Box<Detecting>>> = (0..n).map(|_| None).collect();
    let mut describing: Vec<Option<Describing>> = (0..n).map(|_| None).collect();
    for k in 0..n + DEPTH - 1 {
        if k < n {
            match start(g, imgs[k].0, imgs[k].1, opts) {
                Ok(Started::Done(f)) => out[k] = Some(Ok(f)),
                Ok(Started::Detecting(d)) => detecting[k] = Some(d),
                Err(e) => out[k] = Some(Err(e)),
            }
        }
        if let Some(j) = k.checked_sub(1).filter(|&j| j < n) {
            if let Some(d) = detecting[j].take() {
                match d.select_and_describe() {
                    Ok(s) => describing[j] = Some(s),
                    Err(e) => out[j] = Some(Err(e)),
                }
            }
        }
        if let Some(j) = k.checked_sub(2).filter(|&j| j < n) {
            if let Some(s) = describing[j].take() {
                out[j] = Some(s.finish());
            }
        }
    }
    out.into_iter()
        .map(|r| r.unwrap_or_else(|| Err(Error::Processing("GPU frame was never run".into()))))
        .collect()
}

enum Started<'g> {
    /// Nothing to run on the device (no level has an interior).
    Done(Features),
    Detecting(Box<Detecting<'g>>),
}

/// A frame whose detection submission is in flight.
struct Detecting<'g> {
    g: &'g Gpu,
    opts: DetectorOptions,
    /// Host time spent on this frame's detection so far (its own phases only, so frames
    /// pipelined by `detect_and_describe_many` do not count each other's time).
    detect: std::time::Duration,
    p: PyramidPlan,
    active: Vec<usize>,
    caps: Vec<usize>,
    /// Every pooled buffer the frame holds; returned when it is assembled.
    owned: Vec<wgpu::Buffer>,
    level_bufs: Vec<wgpu::Buffer>,
    score_bufs: Vec<Option<wgpu::Buffer>>,
    smooth_bufs: Vec<Option<wgpu::Buffer>>,
    counts_read: usize,
    cand_reads: Vec<Option<usize>>,
    flight: InFlight<'g>,
}

/// A frame whose description submission is in flight (or that has no key points).
struct Describing<'g> {
    g: &'g Gpu,
    p: PyramidPlan,
    owned: Vec<wgpu::Buffer>,
    chosen: Vec<LevelCandidate>,
    /// `order[j]` is the position in `chosen` of GPU item j (the GPU takes points by level).
    order: Vec<usize>,
    candidates: usize,
    detect_ms: f64,
    /// Host time spent on this frame's description so far.
    describe: std::time::Duration,
    timings: Vec<(&'static str, f64)>,
    reruns: usize,
    /// None when no point was chosen.
    flight: Option<(InFlight<'g>, usize, usize)>,
}

/// Phase 1: checks, plans and submits the detection of `img`.
fn start<'g>(
    g: &'g Gpu,
    img: &Gray8,
    resident: Option<&wgpu::Buffer>,
    opts: &DetectorOptions,
) -> Result<Started<'g>> {
    let t0 = std::time::Instant::now();
    if img.data.len() != img.width * img.height {
        return Err(Error::InvalidInput(format!(
            "gray image buffer holds {} bytes for {}x{}",
            img.data.len(),
            img.width,
            img.height
        )));
    }
    let p = plan(
        img.width,
        img.height,
        opts.levels,
        opts.scale_factor,
        opts.max_side,
        2 * BORDER + 1,
    );
    let active: Vec<usize> = (0..p.levels.len())
        .filter(|&l| has_interior(p.levels[l].width, p.levels[l].height))
        .collect();
    if active.is_empty() {
        // No level has an interior: the reference finds no candidates either.
        return Ok(Started::Done(Features {
            detect_ms: t0.elapsed().as_secs_f64() * 1e3,
            ..Default::default()
        }));
    }
    check_size(&g.ctx, img.width, img.height, 1)?;
    for l in &p.levels {
        check_size(&g.ctx, l.width, l.height, 2)?;
    }

    // Every resampling table of this frame in one upload; offsets in words.
    let mut tables: Vec<u32> = Vec::new();
    let mut table_offs = Vec::new();
    let mut cur = (img.width, img.height);
    let push_tables = |src: (usize, usize), dst: (usize, usize), tables: &mut Vec<u32>| {
        let (tx, ty) = packed_tables(src, dst);
        let off = (tables.len(), tables.len() + tx.len());
        tables.extend(tx);
        tables.extend(ty);
        off
    };
    for r in &p.reduce {
        if let Reduce::Bilinear(w, h) = *r {
            table_offs.push(push_tables(cur, (w, h), &mut tables));
        }
        cur = match *r {
            Reduce::Halve(w, h) | Reduce::Bilinear(w, h) => (w, h),
        };
    }
    for l in 1..p.levels.len() {
        let (a, b) = (&p.levels[l - 1], &p.levels[l]);
        table_offs.push(push_tables(
            (a.width, a.height),
            (b.width, b.height),
            &mut tables,
        ));
    }
    let n_levels = p.levels.len();
    let caps: Vec<usize> = p
        .levels
        .iter()
        .map(|l| {
            g.initial_capacity
                .unwrap_or_else(|| default_capacity(l.width, l.height))
                .max(1)
        })
        .collect();

    let (ctx, statics) = (&g.ctx, &g.statics);
    let mut owned: Vec<wgpu::Buffer> = Vec::new();
    // The frame's bytes: uploaded (and owned, returned with the rest), or read in place from
    // the caller's buffer, which stays the caller's.
    let input = match resident {
        Some(buf) => buf.clone(),
        None => {
            let up = upload(g, &img.data);
            owned.push(up.clone());
            up
        }
    };
    let tab = upload(g, bytemuck::cast_slice(&tables));
    owned.push(tab.clone());
    let mut b = Batch::new(ctx);
    b.pass("pyramid");
    // Working image.
    let mut src = input;
    let mut cur = (img.width, img.height);
    let mut t_i = 0;
    for r in &p.reduce {
        let (d, is_halve) = match *r {
            Reduce::Halve(w, h) => ((w, h), true),
            Reduce::Bilinear(w, h) => ((w, h), false),
        };
        let dst = scratch(g, 4 * words8(d.0 * d.1));
        if is_halve {
            rec_halve(&mut b, ctx, &statics.dummy, &src, cur, &dst, d);
        } else {
            rec_bilinear(&mut b, ctx, &src, cur, &tab, table_offs[t_i], &dst, d);
            t_i += 1;
        }
        owned.push(dst.clone());
        src = dst;
        cur = d;
    }
    let mut level_bufs = vec![src];
    for l in 1..n_levels {
        let (a, d) = (&p.levels[l - 1], &p.levels[l]);
        let dst = scratch(g, 4 * words8(d.width * d.height));
        rec_bilinear(
            &mut b,
            ctx,
            &level_bufs[l - 1],
            (a.width, a.height),
            &tab,
            table_offs[t_i],
            &dst,
            (d.width, d.height),
        );
        t_i += 1;
        owned.push(dst.clone());
        level_bufs.push(dst);
    }
    let counts = scratch(g, 4 * n_levels);
    owned.push(counts.clone());
    b.clear(&counts);
    let mut score_bufs = vec![None; n_levels];
    let mut smooth_bufs = vec![None; n_levels];
    let mut cand_bufs = vec![None; n_levels];
    b.pass("fast");
    for &l in &active {
        let lv = &p.levels[l];
        let s = scratch(g, 4 * words16(lv.width * lv.height));
        rec_fast(
            &mut b,
            ctx,
            &level_bufs[l],
            lv.width,
            lv.height,
            &s,
            opts.threshold,
            opts.rule,
            BORDER,
        );
        owned.push(s.clone());
        score_bufs[l] = Some(s);
    }
    b.pass("nms");
    for &l in &active {
        let lv = &p.levels[l];
        let c = scratch(g, 8 * caps[l]);
        if let Some(s) = &score_bufs[l] {
            rec_nms(&mut b, ctx, s, lv.width, lv.height, &c, &counts, caps[l], l);
        }
        owned.push(c.clone());
        cand_bufs[l] = Some(c);
    }
    b.pass("smooth");
    for &l in &active {
        let lv = &p.levels[l];
        let tmp = scratch(g, 4 * words16(lv.width * lv.height));
        let out = scratch(g, 4 * words8(lv.width * lv.height));
        rec_smooth(&mut b, ctx, &level_bufs[l], &tmp, &out, lv.width, lv.height);
        owned.push(tmp);
        owned.push(out.clone());
        smooth_bufs[l] = Some(out);
    }
    let counts_read = b.read(&counts, 0, 4 * n_levels as u64);
    let mut cand_reads = vec![None; n_levels];
    for &l in &active {
        if let Some(c) = &cand_bufs[l] {
            cand_reads[l] = Some(b.read(c, 0, 8 * caps[l] as u64));
        }
    }
    let flight = b.start(g)?;
    Ok(Started::Detecting(Box::new(Detecting {
        g,
        opts: opts.clone(),
        detect: t0.elapsed(),
        p,
        active,
        caps,
        owned,
        level_bufs,
        score_bufs,
        smooth_bufs,
        counts_read,
        cand_reads,
        flight,
    })))
}

impl<'g> Detecting<'g> {
    /// Phase 2: waits for detection, applies the overflow rule, selects on the host and submits
    /// the description of the chosen points.
    fn select_and_describe(self: Box<Self>) -> Result<Describing<'g>> {
        let Detecting {
            g,
            opts,
            detect,
            p,
            active,
            caps,
            mut owned,
            level_bufs,
            score_bufs,
            smooth_bufs,
            counts_read,
            cand_reads,
            flight,
        } = *self;
        let t0 = std::time::Instant::now();
        let ctx = &g.ctx;
        let n_levels = p.levels.len();
        let (r, t1) = flight.wait()?;
        let count: Vec<usize> = r[counts_read]
            .chunks_exact(4)
            .map(|c| u32::from_le_bytes([c[0], c[1], c[2], c[3]]) as usize)
            .collect();
        let mut per_level: Vec<Vec<LevelCandidate>> = vec![Vec::new(); n_levels];
        let mut overflow = Vec::new();
        for &l in &active {
            if count[l] > caps[l] {
                overflow.push(l);
            } else if let Some(i) = cand_reads[l] {
                per_level[l] = tag(decode_candidates(&r[i], count[l]), l);
            }
        }
        let mut timings = t1;
        let reruns = overflow.len();
        if !overflow.is_empty() {
            // Overflow rule: re-run suppression of those levels with the exact count as
            // capacity. The survivor set is a function of the score map, so the re-run must find
            // that count.
            let counts2 = scratch(g, 4 * n_levels);
            let mut b = Batch::new(ctx);
            b.clear(&counts2);
            b.pass("nms");
            let mut reads = Vec::new();
            for &l in &overflow {
                let lv = &p.levels[l];
                let c = scratch(g, 8 * count[l]);
                if let Some(s) = &score_bufs[l] {
                    rec_nms(
                        &mut b, ctx, s, lv.width, lv.height, &c, &counts2, count[l], l,
                    );
                }
                reads.push((l, b.read(&c, 0, 8 * count[l] as u64)));
                owned.push(c);
            }
            let cr = b.read(&counts2, 0, 4 * n_levels as u64);
            owned.push(counts2);
            let (r2, t2) = b.submit(g)?;
            for (l, i) in reads {
                let n2 = u32::from_le_bytes([
                    r2[cr][4 * l],
                    r2[cr][4 * l + 1],
                    r2[cr][4 * l + 2],
                    r2[cr][4 * l + 3],
                ]) as usize;
                if n2 != count[l] {
                    return Err(Error::Processing(format!(
                        "GPU suppression is not deterministic: level {l} gave {} then {n2} survivors",
                        count[l]
                    )));
                }
                per_level[l] = tag(decode_candidates(&r2[i], n2), l);
            }
            timings.extend(t2);
        }

        let candidates = per_level.iter().map(|c| c.len()).sum();
        let scales: Vec<f64> = p.levels.iter().map(|l| l.scale).collect();
        let budgets = level_budgets(opts.max_keypoints, &scales);
        let mut chosen: Vec<LevelCandidate> = per_level
            .into_iter()
            .zip(&p.levels)
            .zip(&budgets)
            .flat_map(|((c, lv), &bud)| select_level(c, lv.width, lv.height, bud))
            .collect();
        chosen.sort_unstable_by_key(order_key);
        let detect_ms = (detect + t0.elapsed()).as_secs_f64() * 1e3;
        let t1 = std::time::Instant::now();

        let n = chosen.len();
        let mut order: Vec<usize> = (0..n).collect();
        order.sort_by_key(|&i| chosen[i].level);
        let mut flight = None;
        if n > 0 {
            let packed: Vec<u32> = order
                .iter()
                .map(|&i| chosen[i].c.x as u32 | (chosen[i].c.y as u32) << 16)
                .collect();
            let kps = upload(g, bytemuck::cast_slice(&packed));
            let bins = scratch(g, 4 * n);
            let desc = scratch(g, 32 * n);
            let mut ranges = Vec::new();
            let mut j = 0;
            while j < n {
                let l = chosen[order[j]].level as usize;
                let first = j;
                while j < n && chosen[order[j]].level as usize == l {
                    j += 1;
                }
                ranges.push((l, first, j - first));
            }
            let mut b = Batch::new(ctx);
            b.pass("orient");
            for &(l, first, count) in &ranges {
                rec_orient(
                    &mut b,
                    ctx,
                    &level_bufs[l],
                    p.levels[l].width,
                    &kps,
                    &g.statics.orient_tables,
                    &bins,
                    first,
                    count,
                );
            }
            b.pass("describe");
            for &(l, first, count) in &ranges {
                if let Some(sm) = &smooth_bufs[l] {
                    rec_describe(
                        &mut b,
                        ctx,
                        sm,
                        p.levels[l].width,
                        &kps,
                        &bins,
                        &g.statics.pattern,
                        &desc,
                        first,
                        count,
                    );
                }
            }
            let rb = b.read(&bins, 0, 4 * n as u64);
            let rd = b.read(&desc, 0, 32 * n as u64);
            owned.extend([kps, bins, desc]);
            flight = Some((b.start(g)?, rb, rd));
        }
        Ok(Describing {
            g,
            p,
            owned,
            chosen,
            order,
            candidates,
            detect_ms,
            describe: t1.elapsed(),
            timings,
            reruns,
            flight,
        })
    }
}

impl Describing<'_> {
    /// Phase 3: waits for description and writes the key points back in the total order.
    fn finish(self) -> Result<Features> {
        let Describing {
            g,
            p,
            owned,
            chosen,
            order,
            candidates,
            detect_ms,
            describe,
            mut timings,
            reruns,
            flight,
        } = self;
        let t1 = std::time::Instant::now();
        let n = chosen.len();
        let mut keypoints = Vec::with_capacity(n);
        let mut descriptors = Vec::with_capacity(n);
        if let Some((flight, rb, rd)) = flight {
            let (r3, t3) = flight.wait()?;
            timings.extend(t3);
            let gbins: Vec<u8> = r3[rb].chunks_exact(4).map(|c| c[0]).collect();
            let gdesc = decode_descriptors(&r3[rd], n);
            let mut slot = vec![0usize; n];
            for (j, &i) in order.iter().enumerate() {
                slot[i] = j;
            }
            for (k, &j) in chosen.iter().zip(&slot) {
                let lv = &p.levels[k.level as usize];
                let (ox, oy) = lv.map.to_original(k.c.x as f64, k.c.y as f64);
                keypoints.push(Keypoint {
                    x: ox,
                    y: oy,
                    level: k.level,
                    lx: k.c.x,
                    ly: k.c.y,
                    score: k.c.score,
                    bin: gbins[j],
                    scale: lv.scale,
                });
                descriptors.push(gdesc[j]);
            }
        }
        g.release(owned);
        g.add_timings(&timings);
        g.count_overflow_reruns(reruns);
        Ok(Features {
            keypoints,
            descriptors,
            candidates,
            detect_ms,
            describe_ms: (describe + t1.elapsed()).as_secs_f64() * 1e3,
        })
    }
}

fn tag(c: Vec<crate::cpu::nms::Candidate>, level: usize) -> Vec<LevelCandidate> {
    c.into_iter()
        .map(|c| LevelCandidate {
            level: level as u8,
            c,
        })
        .collect()
}
