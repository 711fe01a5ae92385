//! Stable pair IDs. A pair is named after its thermal frame only, so the ID does not change with
//! the clock offset, the tolerance, the RGB stream, or which shard of a flight is processed; it
//! is usable as a file or folder name.
use super::{Frame, FrameLoc};
use std::collections::HashMap;
use std::path::Path;

/// Keeps `[A-Za-z0-9._-]`, turns anything else into `_`; a leading `.` becomes `_` so the ID
/// never names a hidden file.
pub fn sanitise(s: &str) -> String {
    let mut out: String = s
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || matches!(c, '.' | '_' | '-') {
                c
            } else {
                '_'
            }
        })
        .collect();
    if out.starts_with('.') {
        out.replace_range(0..1, "_");
    }
    if out.is_empty() {
        out.push_str("frame");
    }
    out
}

fn stem_of(name: &str) -> &str {
    Path::new(name)
        .file_stem()
        .and_then(|s| s.to_str())
        .unwrap_or(name)
}

/// The ID a frame gets when nothing collides with it: the sanitised file stem, or
/// `<video stem>-f<index, 6 digits>` for a video frame.
pub fn base_id(f: &Frame) -> String {
    match &f.loc {
        FrameLoc::Video { path, index } => {
            let stem = path
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default();
            format!("{}-f{index:06}", sanitise(&stem))
        }
        FrameLoc::File(_) => sanitise(stem_of(&f.name)),
    }
}

/// IDs for `frames`, in the same order, unique among them. Colliding stems (`a.png` and
/// `a.jpg`) take the sanitised full file name instead; what that does not separate (names that
/// differ only in characters the sanitising replaces) keeps the stem and gets `-2`, `-3`, ...
/// in name order. The result
/// depends only on the set of names, not on the order of `frames`.
pub fn frame_ids(frames: &[Frame]) -> Vec<String> {
    let mut ids: Vec<String> = frames.iter().map(base_id).collect();
    let mut count: HashMap<&str, usize> = HashMap::new();
    for id in &ids {
        *count.entry(id.as_str()).or_default() += 1;
    }
    let collided: Vec<bool> = ids.iter().map(|id| count[id.as_str()] > 1).collect();
    let full: Vec<Option<String>> = frames
        .iter()
        .enumerate()
        .map(|(k, f)| {
            (collided[k] && matches!(f.loc, FrameLoc::File(_))).then(|| sanitise(&f.name))
        })
        .collect();
    let mut full_count: HashMap<&str, usize> = HashMap::new();
    for id in full.iter().flatten() {
        *full_count.entry(id.as_str()).or_default() += 1;
    }
    for (k, name) in full.iter().enumerate() {
        if let Some(n) = name.as_ref().filter(|n| full_count[n.as_str()] == 1) {
            ids[k] = n.clone();
        }
    }
    let mut order: Vec<usize> = (0..frames.len()).collect();
    order.sort_by(|&a, &b| {
        (&ids[a], &frames[a].name, frames[a].index).cmp(&(
            &ids[b],
            &frames[b].name,
            frames[b].index,
        ))
    });
    let mut taken: HashMap<String, usize> = HashMap::new();
    for id in &ids {
        taken.entry(id.clone()).or_insert(0);
    }
    let mut seen: HashMap<String, usize> = HashMap::new();
    for &k in &order {
        let n = seen.entry(ids[k].clone()).or_insert(0);
        *n += 1;
        if *n > 1 {
            let mut m = *n;
            let base = ids[k].clone();
            let mut cand = format!("{base}-{m}");
            while taken.contains_key(&cand) {
                m += 1;
                cand = format!("{base}-{m}");
            }
            taken.insert(cand.clone(), 0);
            ids[k] = cand;
        }
    }
    ids
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::PathBuf;

    fn file(name: &str) -> Frame {
        Frame {
            index: 0,
            t: 0.0,
            name: name.into(),
            loc: FrameLoc::File(PathBuf::from("/x").join(name)),
        }
    }

    #[test]
    fn ids_are_stems_and_unique() {
        assert_eq!(sanitise(".hidden ä.png"), "_hidden__.png");
        assert_eq!(sanitise(""), "frame");
        let frames = vec![
            file("T_0001.png"),
            file("a b.png"),
            file("a_b.png"),
            file("x.png"),
            file("x.jpg"),
        ];
        let ids = frame_ids(&frames);
        assert_eq!(ids, ["T_0001", "a_b", "a_b-2", "x.png", "x.jpg"]);
        // The set of names decides, not their order.
        let mut rev = frames.clone();
        rev.reverse();
        let mut ids_rev = frame_ids(&rev);
        ids_rev.reverse();
        assert_eq!(ids, ids_rev);
        let v = Frame {
            index: 12,
            t: 0.0,
            name: "thermal.mkv#12".into(),
            loc: FrameLoc::Video {
                path: PathBuf::from("/f/thermal.mkv"),
                index: 12,
            },
        };
        assert_eq!(frame_ids(&[v]), ["thermal-f000012"]);
    }
}
