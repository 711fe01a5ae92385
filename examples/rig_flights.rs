//! Writes the 20-frame rig flights of docs/BATCH.md ("Measured"): each cut from one verified TNO
//! pair (`tests/common/rig_flight.rs`), its truth in `truth.json`, a `wrong_scene` marker when
//! the thermal and visible frames come from two places.
//!
//! `rig_flights OUT [--rig first|second] NAME=IR:VI:L|D ...`, e.g. `16L=16:16:L W17_14L=17:14:L`
//! (`L`: visible ×0.3 with noise σ 5; `D`: as it is). `first` is the tests' rig (scale 1.8, 1°,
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
        eprintln!("usage: rig_flights OUT [--rig first|second] NAME=IR:VI:L|D ...");
        std::process::exit(2)
    };
    let Some(out) = args.first() else { usage() };
    let mut second = false;
    let mut specs = Vec::new();
    let mut it = args[1..].iter();
    while let Some(a) = it.next() {
        match a.as_str() {
            "--rig" => match it.next().map(String::as_str) {
                Some("first") => second = false,
                Some("second") => second = true,
                _ => usage(),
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
        let Some(row) = irfuse::eval::crossmodal::TNO_TRUTH
            .iter()
            .find(|r| r.0 == ir)
        else {
            eprintln!("rig_flights: no TNO pair {ir}");
            std::process::exit(2)
        };
        if !row.2 {
            eprintln!("rig_flights: TNO pair {ir}'s correction is not verified");
            std::process::exit(2)
        }
        let low = light == "L";
        let mut f = RigFlightSpec::standard(
            tno.join(format!("ir/{ir}.png")),
            tno.join(format!("vi/{vi}.png")),
            20,
            low,
            row.1,
        );
        if second {
            f.scale = 2.0;
            f.rotation_deg = -1.5;
            f.offset = (-18.0, 10.0);
            f.seed = 31;
        }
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
