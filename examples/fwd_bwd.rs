//! Forward and backward dense registration of every pair of a TRUTH.json: thermal onto visible
//! (as the product registers) and visible onto thermal from the inverse start, and how far the
//! forward optimum lies from the inverse of the backward one (thermal px). A diagnostic for
//! `docs/CROSSMODAL.md` ("Never lie", forward and backward): one JSON line per pair and mode.
//!
//! `cargo run --release --example fwd_bwd -- TRUTH.json [hint,prior] [MAX_HINT_MOVE]`
use irfuse::eval::TruthSet;
use irfuse::geometry::{ErrorUnit, Homography};
use irfuse::image::Gray8;
use irfuse::register::dense::{register_dense, DenseOptions, DenseResult};
use std::path::Path;

fn load_gray(base: &Path, rel: &str) -> irfuse::Result<Gray8> {
    Ok(irfuse::cpu::gray::gray_of(&irfuse::io::read::load_rgb(
        &base.join(rel),
    )?))
}

/// The optimum (claimed or refused), whether it was claimed, and the refusal's kind.
fn run(
    src: &Gray8,
    dst: &Gray8,
    init: Option<&Homography>,
    opts: &DenseOptions,
) -> (Option<DenseResult>, bool, String) {
    match register_dense(src, dst, init, opts) {
        Ok(r) => (Some(r), true, "ok".into()),
        Err(f) => (f.partial.map(|p| *p), false, format!("{:?}", f.kind)),
    }
}

fn main() -> irfuse::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let truth_path = Path::new(args.first().ok_or_else(|| {
        irfuse::Error::InvalidInput("usage: fwd_bwd TRUTH.json [hint,prior] [MAX_HINT_MOVE]".into())
    })?);
    let modes = args.get(1).map_or("hint,prior", String::as_str);
    let hint_move: Option<f64> = args.get(2).and_then(|v| v.parse().ok());
    let set = TruthSet::load(truth_path)?;
    let base = truth_path.parent().unwrap_or(Path::new("."));
    let mut base_opts = DenseOptions::default();
    if let Some(m) = hint_move {
        base_opts.bounds.hint_move = m;
    }
    for p in &set.pairs {
        let (src, dst) = (load_gray(base, &p.src)?, load_gray(base, &p.dst)?);
        let truth = Homography::from_rows(&p.homography);
        let size = (src.width, src.height);
        for mode in modes.split(',') {
            let mut fo = base_opts.clone();
            let mut bo = base_opts.clone();
            let (finit, binit) = match mode {
                "hint" => {
                    let Some(s) = p.scale_hint else { continue };
                    fo.scale_hint = Some(s);
                    fo.search = false;
                    bo.scale_hint = Some(1.0 / s);
                    bo.search = false;
                    (None, None)
                }
                "prior" => {
                    let Some(h) = &p.prior else { continue };
                    let h = Homography::from_rows(h);
                    fo.search = false;
                    bo.search = false;
                    (Some(h), h.inverse())
                }
                _ => continue,
            };
            let (f, fok, fkind) = run(&src, &dst, finit.as_ref(), &fo);
            let (b, bok, bkind) = run(&dst, &src, binit.as_ref(), &bo);
            let err = |h: &Homography| {
                if p.no_truth {
                    f64::NAN
                } else {
                    h.corner_error(&truth, size, ErrorUnit::Src)
                }
            };
            let binv = b.as_ref().and_then(|b| b.homography.inverse());
            let gap = match (&f, &binv) {
                (Some(f), Some(bi)) => f.homography.corner_error(bi, size, ErrorUnit::Src),
                _ => f64::NAN,
            };
            let line = serde_json::json!({
                "name": p.src, "origin": p.origin, "subset": p.subset, "part": p.part,
                "mode": mode, "no_truth": p.no_truth, "w": src.width, "h": src.height,
                "f_ok": fok, "f_kind": fkind,
                "f_err": f.as_ref().map(|f| err(&f.homography)),
                "f_conf": f.as_ref().map(|f| f.confidence),
                "f_margin": f.as_ref().map(|f| f.margin),
                "f_z": f.as_ref().map(|f| f.nmi_z),
                "b_ok": bok, "b_kind": bkind,
                "b_err": binv.as_ref().map(err),
                "b_conf": b.as_ref().map(|b| b.confidence),
                "b_margin": b.as_ref().map(|b| b.margin),
                "b_z": b.as_ref().map(|b| b.nmi_z),
                "gap": gap,
            });
            println!("{line}");
        }
    }
    Ok(())
}
