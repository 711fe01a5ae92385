//! Per-box temperatures and hot spots on a FLIR radiometric file, a YOLO dataset from a batch
//! run, and `batch --hotspots`.
use super::*;

#[test]
fn a_box_around_the_hot_mug_reports_its_temperatures_as_temps_does() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let t = temps_csv(&mug(), d);
    let (h, w) = (t.len(), t[0].len());
    // The hottest pixel of the frame and a 41×41 box around it.
    let (mut hx, mut hy, mut hmax) = (0, 0, f64::NEG_INFINITY);
    for (y, row) in t.iter().enumerate() {
        for (x, &v) in row.iter().enumerate() {
            if v > hmax {
                (hx, hy, hmax) = (x, y, v);
            }
        }
    }
    let (x0, y0) = (hx.saturating_sub(20), hy.saturating_sub(20));
    let (x1, y1) = ((hx + 21).min(w), (hy + 21).min(h));
    let report = d.join("mug.json");
    let fused = d.join("mug.png");
    assert_eq!(
        irfuse(&[
            "fuse",
            "--thermal",
            s(&mug()),
            "-o",
            s(&fused),
            "--report",
            s(&report),
            "--backend",
            "cpu",
            "--no-metrics"
        ])
        .status
        .code(),
        Some(0)
    );
    let l = d.join("mug.txt");
    std::fs::write(
        &l,
        format!(
            "0 {} {} {} {}\n",
            (x0 + x1) as f64 / 2.0 / w as f64,
            (y0 + y1) as f64 / 2.0 / h as f64,
            (x1 - x0) as f64 / w as f64,
            (y1 - y0) as f64 / h as f64
        ),
    )
    .unwrap();
    let (o, j, c) = (d.join("rgb.txt"), d.join("b.json"), d.join("b.csv"));
    // The thermal file comes from the report's inputs.src.
    let out = irfuse(&[
        "boxes",
        s(&l),
        "--report",
        s(&report),
        "--from",
        "thermal",
        "--to",
        "rgb",
        "-o",
        s(&o),
        "--json",
        s(&j),
        "--csv",
        s(&c),
    ]);
    assert_eq!(out.status.code(), Some(0));
    let v = json(&j);
    let tt = &v["boxes"][0]["temperatures"];
    let mut inside: Vec<f64> = Vec::new();
    let mut ring = Vec::new();
    for (y, row) in t.iter().enumerate() {
        for (x, &val) in row.iter().enumerate() {
            let ins = x >= x0 && x < x1 && y >= y0 && y < y1;
            let near = x + 3 >= x0 && x < x1 + 3 && y + 3 >= y0 && y < y1 + 3;
            if ins {
                inside.push(val);
            } else if near {
                ring.push(val);
            }
        }
    }
    inside.sort_by(f64::total_cmp);
    let mean = inside.iter().sum::<f64>() / inside.len() as f64;
    let ring_mean = ring.iter().sum::<f64>() / ring.len() as f64;
    let p95 = inside[(0.95 * inside.len() as f64).ceil() as usize - 1];
    // temps.csv holds °C to 0.01 (or finer): agree to that.
    let close = |a: &serde_json::Value, b: f64| (a.as_f64().unwrap() - b).abs() < 0.002;
    assert!(
        close(&tt["max_c"], hmax),
        "max {} vs temps {hmax}",
        tt["max_c"]
    );
    assert!(close(&tt["min_c"], inside[0]));
    assert!(close(&tt["mean_c"], mean));
    assert!(close(&tt["p95_c"], p95));
    assert!(close(&tt["ring_mean_c"], ring_mean));
    assert!(close(&tt["delta_t_c"], hmax - ring_mean));
    assert_eq!(tt["pixels"], inside.len());
    // The mug is hot: well above the room.
    assert!(hmax > 45.0 && hmax - ring_mean > 5.0, "{hmax} {ring_mean}");
    let csv = std::fs::read_to_string(&c).unwrap();
    let row: Vec<&str> = csv.lines().nth(1).unwrap().split(',').collect();
    assert!(
        (row[15].parse::<f64>().unwrap() - hmax).abs() < 0.002,
        "{csv}"
    );
    // From the RGB side: the box carried back to the thermal frame has the temperatures of the
    // thermal pixels under its carried box.
    let back = d.join("back.json");
    assert_eq!(
        irfuse(&[
            "boxes",
            s(&o),
            "--report",
            s(&report),
            "--from",
            "rgb",
            "--to",
            "thermal",
            "-o",
            s(&d.join("back.txt")),
            "--json",
            s(&back),
            "--thermal",
            s(&mug())
        ])
        .status
        .code(),
        Some(0)
    );
    let bb = &json(&back)["boxes"][0];
    assert!(close(&bb["temperatures"]["max_c"], hmax));
    // Hot spots above 45 °C: the hottest holds the frame's maximum; CSV, JSON and GeoJSON agree.
    let (hc, hj, hg) = (d.join("h.csv"), d.join("h.json"), d.join("h.geojson"));
    assert_eq!(
        irfuse(&[
            "hotspots",
            "--report",
            s(&report),
            "--above",
            "45",
            "--min-area",
            "20",
            "--csv",
            s(&hc),
            "--json",
            s(&hj),
            "--geojson",
            s(&hg)
        ])
        .status
        .code(),
        Some(0)
    );
    let spots = json(&hj)["hotspots"].as_array().unwrap().clone();
    assert!(!spots.is_empty());
    assert!(close(&spots[0]["temperatures"]["max_c"], hmax));
    let pk = &spots[0]["peak_px"];
    assert_eq!(
        (
            pk[0].as_u64().unwrap() as usize,
            pk[1].as_u64().unwrap() as usize
        ),
        (hx, hy)
    );
    assert!(spots[0]["rgb_box_px"].is_array());
    assert_eq!(
        std::fs::read_to_string(&hc).unwrap().lines().count(),
        spots.len() + 1
    );
    let g = json(&hg);
    assert_eq!(g["type"], "FeatureCollection");
    assert_eq!(g["features"].as_array().unwrap().len(), spots.len());
    // The mug's own EXIF carries GPS (49.0107 N, 8.4184 E, no altitude), read into the report's
    // metadata: each spot is a Point at the camera position.
    let own = &json(&report)["inputs"]["metadata"]["thermal"]["gps"];
    let lon = own["longitude"]
        .as_f64()
        .expect("the mug's EXIF GPS in the report");
    let lat = own["latitude"].as_f64().unwrap();
    let c = &g["features"][0]["geometry"]["coordinates"];
    assert_eq!(g["features"][0]["geometry"]["type"], "Point");
    assert!(
        (c[0].as_f64().unwrap() - lon).abs() < 1e-9 && (c[1].as_f64().unwrap() - lat).abs() < 1e-9
    );
    // With the frame's GPS in the report (the drone-metadata contract): a Point per spot.
    let mut rv = json(&report);
    rv["inputs"]["metadata"] = serde_json::json!({"thermal": {"gps": {"latitude": 54.32,
        "longitude": 10.12, "altitude_m": 61.5}}});
    rv["ground_sample_distance_mm"] = serde_json::json!({"thermal": 2.0, "rgb": 0.5});
    let rg = d.join("gps.json");
    std::fs::write(&rg, rv.to_string()).unwrap();
    assert_eq!(
        irfuse(&[
            "hotspots",
            "--report",
            s(&rg),
            "--thermal",
            s(&mug()),
            "--above",
            "45",
            "--min-area",
            "20",
            "--geojson",
            s(&hg),
            "--json",
            s(&hj)
        ])
        .status
        .code(),
        Some(0)
    );
    let g = json(&hg);
    assert_eq!(
        g["features"][0]["geometry"]["coordinates"],
        serde_json::json!([10.12, 54.32, 61.5])
    );
    let s0 = &json(&hj)["hotspots"][0];
    let b = s0["thermal_box_px"].as_array().unwrap();
    let wmm = (b[2].as_f64().unwrap() - b[0].as_f64().unwrap()) * 2.0;
    assert!((s0["size_mm"][0].as_f64().unwrap() - wmm).abs() < 1e-9);
    // A non-radiometric thermal file named explicitly is an error.
    let png = d.join("gray.png");
    image::GrayImage::new(8, 8).save(&png).unwrap();
    assert_eq!(
        irfuse(&[
            "hotspots",
            "--report",
            s(&report),
            "--thermal",
            s(&png),
            "--above",
            "45"
        ])
        .status
        .code(),
        Some(2)
    );
}

/// A YOLO data.yaml as the few keys a trainer reads (an independent, minimal YAML subset).
#[test]
fn a_dataset_from_a_batch_run_reads_back_as_yolo() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let spec = FlightSpec {
        captures: 18,
        times: SynthTimes::Csv,
        dropped_thermal: vec![],
        dropped_rgb: vec![],
        duplicated_thermal: vec![],
        duplicated_rgb: vec![],
        rgb_extra: (0, 0),
        ..FlightSpec::default()
    };
    let t = write_flight(&d.join("flight"), &spec).unwrap();
    // One truncated thermal frame: its pair fails and is left out.
    let (bad, _) = t.pairs[5].clone();
    let p = t.thermal.join(&bad);
    let bytes = std::fs::read(&p).unwrap();
    std::fs::write(&p, &bytes[..bytes.len() / 3]).unwrap();
    let out = d.join("out");
    let mut c = Command::new(common::bin());
    c.args(["batch", "--backend", "cpu", "--jobs", "2", "--no-html"])
        .arg("--thermal")
        .arg(&t.thermal)
        .arg("--rgb")
        .arg(&t.rgb)
        .arg("--out")
        .arg(&out);
    if let (Some(a), Some(b)) = (&t.thermal_times, &t.rgb_times) {
        c.arg("--thermal-times").arg(a).arg("--rgb-times").arg(b);
    }
    assert_eq!(
        c.output().unwrap().status.code(),
        Some(1),
        "one pair failed"
    );
    // Labels on the RGB frames: one box in the middle of each, named by the frame's stem.
    let labels = d.join("labels");
    std::fs::create_dir_all(&labels).unwrap();
    for (_, rgb) in &t.pairs {
        let stem = Path::new(rgb).file_stem().unwrap().to_str().unwrap();
        std::fs::write(labels.join(format!("{stem}.txt")), "1 0.5 0.5 0.2 0.25\n").unwrap();
    }
    std::fs::write(labels.join("classes.txt"), "crack\nerosion\n").unwrap();
    let ds = d.join("ds");
    let run_db = out.join("run.sqlite");
    let o = irfuse(&[
        "dataset",
        "--run",
        s(&run_db),
        "--out",
        s(&ds),
        "--labels",
        s(&labels),
        "--labels-on",
        "rgb",
        "--images",
        "fused,rgb,thermal",
        "--split",
        "0.6,0.2,0.2",
        "--seed",
        "3",
        "--segment-frames",
        "4",
    ]);
    assert_eq!(o.status.code(), Some(0));
    assert!(String::from_utf8_lossy(&o.stderr).contains("left out pair"));
    let (keys, names) = read_data_yaml(&ds.join("data.yaml"));
    assert_eq!(keys["nc"], "2");
    assert_eq!(names[&0], "crack");
    assert_eq!(names[&1], "erosion");
    let root = PathBuf::from(&keys["path"]);
    let manifest = json(&ds.join("dataset.json"));
    let mut split_of_pair: BTreeMap<String, String> = BTreeMap::new();
    let mut n_images = 0;
    for split in ["train", "val", "test"] {
        let img_dir = root.join(&keys[split]);
        let lab_dir = root.join(keys[split].replacen("images", "labels", 1));
        for e in std::fs::read_dir(&img_dir).unwrap() {
            let img = e.unwrap().path();
            n_images += 1;
            let stem = img.file_stem().unwrap().to_str().unwrap().to_string();
            let lab = lab_dir.join(format!("{stem}.txt"));
            let l = read_yolo(&lab);
            let size = size_of(&img);
            assert_eq!(l.len(), 1, "{lab:?}");
            assert_eq!(l[0].0, 1);
            let b = yolo_box(&l[0].1, size);
            let pair = stem.rsplit_once('_').unwrap().0.to_string();
            if let Some(prev) = split_of_pair.insert(pair.clone(), split.to_string()) {
                assert_eq!(prev, split, "every image of a pair in one split");
            }
            if stem.ends_with("_thermal") {
                // The RGB box carried by the true homography (registration error allowed).
                let hi = inverse(&t.homography);
                let rs = spec.rgb_size;
                let rb = [
                    0.4 * rs.0 as f64,
                    0.375 * rs.1 as f64,
                    0.6 * rs.0 as f64,
                    0.625 * rs.1 as f64,
                ];
                let tb = truth_box(&hi, rb, size).unwrap();
                assert!(iou(b, tb) > 0.9, "{stem}: {b:?} vs {tb:?}");
            } else {
                assert!((b[0] - 0.4 * size.0 as f64).abs() < 0.01, "{stem}: {b:?}");
            }
        }
    }
    let done = t.pairs.len() - 1;
    let left: Vec<&serde_json::Value> = manifest["left_out"].as_array().unwrap().iter().collect();
    assert!(left
        .iter()
        .any(|l| l["reason"].as_str().unwrap().starts_with("failed")));
    let guards = left
        .iter()
        .filter(|l| l["reason"].as_str().unwrap().starts_with("guard"))
        .count();
    assert_eq!(n_images, 3 * (done - guards));
    assert_eq!(split_of_pair.len(), done - guards);
    // Neighbouring pairs (consecutive in time, both kept) never straddle two splits unless a
    // time gap separates them; here the flight has none, so split changes only across a guard.
    let order: Vec<String> = manifest["segments"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["split"].as_str().unwrap().to_string())
        .collect();
    assert!(order.iter().any(|s| s == "val") && order.iter().any(|s| s == "test"));
    let conn = rusqlite::Connection::open(&run_db).unwrap();
    let ids: Vec<String> = conn
        .prepare("SELECT id FROM pairs ORDER BY seq")
        .unwrap()
        .query_map([], |r| r.get(0))
        .unwrap()
        .map(|r| r.unwrap())
        .collect();
    for w in ids.windows(2) {
        if let (Some(a), Some(b)) = (split_of_pair.get(&w[0]), split_of_pair.get(&w[1])) {
            assert_eq!(
                a, b,
                "neighbours {} and {} straddle {a} and {b}",
                w[0], w[1]
            );
        }
    }
    // Deterministic: the same command gives the same dataset.
    let ds2 = d.join("ds2");
    assert_eq!(
        irfuse(&[
            "dataset",
            "--run",
            s(&run_db),
            "--out",
            s(&ds2),
            "--labels",
            s(&labels),
            "--images",
            "fused,rgb,thermal",
            "--split",
            "0.6,0.2,0.2",
            "--seed",
            "3",
            "--segment-frames",
            "4"
        ])
        .status
        .code(),
        Some(0)
    );
    let a = std::fs::read_to_string(ds.join("dataset.json")).unwrap();
    let b = std::fs::read_to_string(ds2.join("dataset.json")).unwrap();
    assert_eq!(a.replace(s(&ds), "X"), b.replace(s(&ds2), "X"));
    // An existing dataset is not overwritten without --force.
    assert_eq!(
        irfuse(&["dataset", "--run", s(&run_db), "--out", s(&ds)])
            .status
            .code(),
        Some(2)
    );
}

#[test]
fn batch_hotspots_go_into_the_database_and_the_report() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let (th, rgb) = (d.join("thermal"), d.join("rgb"));
    std::fs::create_dir_all(&th).unwrap();
    std::fs::create_dir_all(&rgb).unwrap();
    let input = irfuse::io::thermal::load_thermal_input(&mug()).unwrap();
    let vis = input.visible.clone().unwrap();
    let img = image::RgbImage::from_raw(vis.width as u32, vis.height as u32, vis.data).unwrap();
    let (mut tc, mut rc) = (
        String::from("path,timestamp\n"),
        String::from("path,timestamp\n"),
    );
    for i in 0..3 {
        std::fs::copy(mug(), th.join(format!("t{i}.jpg"))).unwrap();
        img.save(rgb.join(format!("v{i}.png"))).unwrap();
        let (tf, vf) = (th.join(format!("t{i}.jpg")), rgb.join(format!("v{i}.png")));
        tc.push_str(&format!("{},{}\n", tf.display(), i as f64));
        rc.push_str(&format!("{},{}\n", vf.display(), i as f64));
    }
    std::fs::write(d.join("t.csv"), tc).unwrap();
    std::fs::write(d.join("v.csv"), rc).unwrap();
    let h = input.alignment.unwrap();
    let rows: Vec<Vec<f64>> = (0..3)
        .map(|r| (0..3).map(|c| h[(r, c)]).collect())
        .collect();
    std::fs::write(
        d.join("prior.json"),
        serde_json::json!({"homography": rows}).to_string(),
    )
    .unwrap();
    let out = d.join("out");
    let o = irfuse(&[
        "batch",
        "--thermal",
        s(&th),
        "--rgb",
        s(&rgb),
        "--out",
        s(&out),
        "--thermal-times",
        s(&d.join("t.csv")),
        "--rgb-times",
        s(&d.join("v.csv")),
        "--offset-ms",
        "0",
        "--backend",
        "cpu",
        "--prior",
        s(&d.join("prior.json")),
        "--register",
        "features",
        "--fallback",
        "prior",
        "--no-metrics",
        "--hotspots",
        "above=45,min-area=20",
    ]);
    assert_eq!(o.status.code(), Some(0));
    let db = out.join("run.sqlite");
    let conn = rusqlite::Connection::open(&db).unwrap();
    let version: String = conn
        .query_row(
            "SELECT value FROM meta WHERE key = 'schema_version'",
            [],
            |r| r.get(0),
        )
        .unwrap();
    assert_eq!(version, "2");
    let per_pair: Vec<(String, i64, f64)> = conn
        .prepare("SELECT pair_id, COUNT(*), MAX(max_c) FROM hotspots GROUP BY pair_id ORDER BY 1")
        .unwrap()
        .query_map([], |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?)))
        .unwrap()
        .map(|r| r.unwrap())
        .collect();
    assert_eq!(per_pair.len(), 3, "every pair searched");
    let t = temps_csv(&mug(), d);
    let hmax = t
        .iter()
        .flatten()
        .copied()
        .fold(f64::NEG_INFINITY, f64::max);
    for (_, n, m) in &per_pair {
        assert!(*n >= 1 && *n == per_pair[0].1);
        assert!((m - hmax).abs() < 0.002, "{m} vs {hmax}");
    }
    let html = std::fs::read_to_string(out.join("report.html")).unwrap();
    let total: i64 = per_pair.iter().map(|p| p.1).sum();
    assert!(
        html.contains(&format!("data-hotspots=\"{total}\"")),
        "hot spots listed"
    );
    // `hotspots --run` reads the same run.
    let j = d.join("run.json");
    assert_eq!(
        irfuse(&[
            "hotspots",
            "--run",
            s(&db),
            "--above",
            "45",
            "--min-area",
            "20",
            "--json",
            s(&j)
        ])
        .status
        .code(),
        Some(0)
    );
    assert_eq!(json(&j)["hotspots"].as_array().unwrap().len() as i64, total);
}

/// `hotspots --run` reads a run's DJI frames with the run's own `--dji-sdk` (recorded in its
/// options), not only `IRFUSE_DJI_SDK`: without it the pairs would have no temperatures.
#[cfg(all(target_os = "linux", target_arch = "x86_64"))]
#[test]
fn hotspots_of_a_run_use_the_runs_dji_sdk() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let (th, rgb) = (d.join("thermal"), d.join("rgb"));
    std::fs::create_dir_all(&th).unwrap();
    std::fs::create_dir_all(&rgb).unwrap();
    let sample = common::shared_data("dji/M3T_0001_R.JPG");
    let sdk = common::shared_data("dji-sdk/linux-x64");
    let (mut tc, mut rc) = (
        String::from("path,timestamp\n"),
        String::from("path,timestamp\n"),
    );
    for i in 0..2 {
        let (tf, vf) = (th.join(format!("t{i}.jpg")), rgb.join(format!("v{i}.png")));
        std::fs::copy(&sample, &tf).unwrap();
        image::RgbImage::from_pixel(640, 512, image::Rgb([90, 90, 90]))
            .save(&vf)
            .unwrap();
        tc.push_str(&format!("{},{}\n", tf.display(), i as f64));
        rc.push_str(&format!("{},{}\n", vf.display(), i as f64));
    }
    std::fs::write(d.join("t.csv"), tc).unwrap();
    std::fs::write(d.join("v.csv"), rc).unwrap();
    std::fs::write(
        d.join("prior.json"),
        r#"{"homography": [[1,0,0],[0,1,0],[0,0,1]]}"#,
    )
    .unwrap();
    let out = d.join("out");
    let run = |args: &[&str]| {
        let o = Command::new(common::bin())
            .args(args)
            .env_remove("IRFUSE_DJI_SDK")
            .output()
            .unwrap();
        eprintln!("{}", String::from_utf8_lossy(&o.stderr));
        o
    };
    let o = run(&[
        "batch",
        "--thermal",
        s(&th),
        "--rgb",
        s(&rgb),
        "--out",
        s(&out),
        "--thermal-times",
        s(&d.join("t.csv")),
        "--rgb-times",
        s(&d.join("v.csv")),
        "--offset-ms",
        "0",
        "--backend",
        "cpu",
        "--prior",
        s(&d.join("prior.json")),
        "--register",
        "features",
        "--fallback",
        "prior",
        "--no-metrics",
        "--no-html",
        "--dji-sdk",
        s(&sdk),
    ]);
    assert_eq!(o.status.code(), Some(0));
    let opts = irfuse::io::thermal::ThermalOptions {
        dji_sdk: Some(sdk.clone()),
        ..Default::default()
    };
    let c = irfuse::io::thermal::load_thermal_input_with(&sample, &opts)
        .unwrap()
        .celsius
        .unwrap();
    let hmax = c.data.iter().copied().fold(f32::NEG_INFINITY, f32::max) as f64;
    let j = d.join("spots.json");
    let above = format!("{}", (hmax - 3.0).floor());
    let o = run(&[
        "hotspots",
        "--run",
        s(&out.join("run.sqlite")),
        "--above",
        &above,
        "--min-area",
        "1",
        "--json",
        s(&j),
    ]);
    assert_eq!(o.status.code(), Some(0));
    let v = json(&j);
    assert_eq!(v["skipped"].as_array().unwrap().len(), 0, "{v}");
    let spots = v["hotspots"].as_array().unwrap();
    assert!(spots.len() >= 2, "{v}");
    let m = spots
        .iter()
        .map(|h| h["temperatures"]["max_c"].as_f64().unwrap())
        .fold(f64::NEG_INFINITY, f64::max);
    assert!((m - hmax).abs() < 1e-3, "{m} vs the SDK's {hmax}");
}
