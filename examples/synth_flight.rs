//! Writes a generated flight (for the batch benchmark): `synth_flight DIR CAPTURES [TxH:RxH]`.
#[path = "../tests/common/synth.rs"]
mod synth;

use synth::{write_flight, FlightSpec};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.len() < 3 {
        eprintln!("usage: synth_flight DIR CAPTURES [640x512:1920x1080]");
        std::process::exit(2);
    }
    let size = |s: &str| -> (usize, usize) {
        let (w, h) = s.split_once('x').expect("WxH");
        (w.parse().expect("width"), h.parse().expect("height"))
    };
    let (t, r) = args
        .get(3)
        .map(String::as_str)
        .unwrap_or("640x512:1920x1080")
        .split_once(':')
        .expect("THERMAL:RGB");
    let spec = FlightSpec {
        captures: args[2].parse().expect("CAPTURES"),
        thermal_size: size(t),
        rgb_size: size(r),
        ..FlightSpec::default()
    };
    match write_flight(std::path::Path::new(&args[1]), &spec) {
        Ok(truth) => println!(
            "{} pairs, offset {:.3} s: --thermal {} --rgb {} --thermal-times {} --rgb-times {}",
            truth.pairs.len(),
            truth.offset_s,
            truth.thermal.display(),
            truth.rgb.display(),
            truth
                .thermal_times
                .as_ref()
                .map(|p| p.display().to_string())
                .unwrap_or_default(),
            truth
                .rgb_times
                .as_ref()
                .map(|p| p.display().to_string())
                .unwrap_or_default(),
        ),
        Err(e) => {
            eprintln!("synth_flight: {e}");
            std::process::exit(1);
        }
    }
}
