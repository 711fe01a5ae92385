//! Writes the 20-frame rig flights of docs/BATCH.md ("Measured"): each cut from one verified TNO
//! pair (`tests/common/rig_flight.rs`), its truth in `truth.json`, a `wrong_scene` marker when
//! the thermal and visible frames come from two places.
//!
//! `rig_flights OUT [--rig first|second] [--more DIR] NAME=IR:VI:L|D ...`, e.g. `16L=16:16:L
//! W17_14L=17:14:L` (`L`: visible ×0.3 with noise σ 5; `D`: as it is). With `--more DIR` (the
//! further held-out TNO scenes of `scripts/tno-more-pairs.py`), `IR` or `VI` may name one of
//! them as `more/NAME` (its verified correction from `docs/xmodal_truth.txt`), e.g.
//! `tankD=more/tank:more/tank:D`. `first` is the tests' rig (scale 1.8, 1°,
//! thermal centre 20, −14 RGB px off, noise seed 14; `--scale-hint 1.8`), `second` the held-out
//! rig (scale 2.0, −1.5°, −18, +10, seed 31; `--scale-hint 2.0`). Then
//! `scripts/rig-flights.sh` runs and scores them.
#[path = "../tests/common/rig_flight.rs"]
mod rig_flight;

use rig_flight::{write_rig_flight, RigFlightSpec};
use std::path::{Path, PathBuf};

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let usage = || -> ! {
        eprintln!("usage: rig_flights OUT [--rig first|second] [--more DIR] NAME=IR:VI:L|D ...");
        std::process::exit(2)
    };
    let Some(out) = args.first() else { usage() };
    let mut second = false;
    let mut more: Option<PathBuf> = None;
    let mut specs = Vec::new();
    let mut it = args[1..].iter();
    while let Some(a) = it.next() {
        match a.as_str() {
            "--rig" => match it.next().map(String::as_str) {
                Some("first") => second = false,
                Some("second") => second = true,
                _ => usage(),
            },
            "--more" => match it.next() {
                Some(d) => more = Some(PathBuf::from(d)),
                None => usage(),
            },
            s => specs.push(s.to_string()),
        }
    }
    if specs.is_empty() {
        usage()
    }
    let tno = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data/ivf/tno");
    for s in &specs {
        let Some((name, spec)) = s.split_once('=') else {
            usage()
        };
        let p: Vec<&str> = spec.split(':').collect();
        let [ir, vi, light] = p[..] else { usage() };
        let Some((ir_path, correction)) = source(&tno, more.as_deref(), ir, true) else {
            std::process::exit(2)
        };
        let Some((vi_path, _)) = source(&tno, more.as_deref(), vi, false) else {
            std::process::exit(2)
        };
        // A wrong-scene flight over frames of another size: the other place's visible image is
        // resampled to the infrared one's size (the cutting assumes one registered frame size).
        let vi_path = if ir != vi {
            fit_to(
                &vi_path,
                &ir_path,
                &PathBuf::from(out).join(format!("{name}.vi.png")),
            )
        } else {
            vi_path
        };
        let low = light == "L";
        let f = RigFlightSpec::standard(ir_path, vi_path, 20, low, correction);
        let f = if second { f.on_second_rig() } else { f };
        let dir = PathBuf::from(out).join(name);
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("output folder");
        let flight = write_rig_flight(&dir, &f);
        std::fs::write(
            dir.join("truth.json"),
            serde_json::to_string(&flight.truth).expect("truth"),
        )
        .expect("truth.json");
        if ir != vi {
            std::fs::write(dir.join("wrong_scene"), "").expect("marker");
        }
        println!("{name}: {}", dir.display());
    }
}

/// The image of scene `id` (`NN`: a TNO pair of the set; `more/NAME`: a further TNO scene under
/// `more`) and its verified correction; `None` after saying why.
fn source(
    tno: &Path,
    more: Option<&Path>,
    id: &str,
    infrared: bool,
) -> Option<(PathBuf, [f64; 9])> {
    let kind = if infrared { "ir" } else { "vi" };
    if let Some(name) = id.strip_prefix("more/") {
        let Some(dir) = more else {
            eprintln!("rig_flights: {id} needs --more DIR");
            return None;
        };
        let extra = match irfuse::eval::xmodal::extra_corrections() {
            Ok(e) => e,
            Err(e) => {
                eprintln!("rig_flights: {e}");
                return None;
            }
        };
        let Some((_, h, true)) = extra
            .iter()
            .find(|(n, ..)| *n == format!("tno-more/{name}"))
        else {
            eprintln!("rig_flights: {id} has no verified correction");
            return None;
        };
        let r = h.rows();
        return Some((
            dir.join(format!("{kind}/{name}.png")),
            [r[0], r[1], r[2]].concat().try_into().ok()?,
        ));
    }
    let Some(row) = irfuse::eval::crossmodal::TNO_TRUTH
        .iter()
        .find(|r| r.0 == id)
    else {
        eprintln!("rig_flights: no TNO pair {id}");
        return None;
    };
    if !row.2 {
        eprintln!("rig_flights: TNO pair {id}'s correction is not verified");
        return None;
    }
    Some((tno.join(format!("{kind}/{id}.png")), row.1))
}

/// `vi` resampled to the size of `like` (written to `to`), or `vi` itself when the sizes agree.
fn fit_to(vi: &Path, like: &Path, to: &Path) -> PathBuf {
    let size = |p: &Path| image::image_dimensions(p).expect("an image");
    let b = size(like);
    // Decoded only when it must be resampled: the TNO pairs all share one size.
    if size(vi) == b {
        return vi.to_path_buf();
    }
    std::fs::create_dir_all(to.parent().expect("a folder")).expect("output folder");
    image::open(vi)
        .expect("visible image")
        .resize_exact(b.0, b.1, image::imageops::FilterType::Triangle)
        .save(to)
        .expect("resampled visible image");
    to.to_path_buf()
}
