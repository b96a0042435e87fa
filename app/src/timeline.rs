//! The readouts the viewer can show: received live from a running fusion (the oldest dropped beyond a
//! capacity, so memory stays bounded on long recordings) or loaded from a `polfuse fuse` output folder.

use anyhow::Context;
use polfuse::fuse::{Method, Readout};
use polfuse_io::output::npy::read_stack;
use polfuse_io::PolarizationImage;
use std::collections::VecDeque;
use std::path::Path;

/// Readouts in time order, addressed by their index in the whole run.
pub struct Timeline {
    readouts: VecDeque<Readout>,
    capacity: usize,
    /// Index (in the run) of the first readout still held.
    first: usize,
}

impl Timeline {
    pub fn new(capacity: usize) -> Self {
        Self {
            readouts: VecDeque::new(),
            capacity: capacity.max(1),
            first: 0,
        }
    }

    /// Appends the next readout, dropping the oldest when full.
    pub fn push(&mut self, r: Readout) {
        if self.readouts.len() == self.capacity {
            self.readouts.pop_front();
            self.first += 1;
        }
        self.readouts.push_back(r);
    }

    /// The run indices held, or None when empty.
    pub fn range(&self) -> Option<(usize, usize)> {
        (!self.readouts.is_empty()).then(|| (self.first, self.first + self.readouts.len() - 1))
    }

    /// The readout with run index `k`, if still held.
    pub fn get(&self, k: usize) -> Option<&Readout> {
        self.readouts.get(k.checked_sub(self.first)?)
    }

    /// Loads a `polfuse fuse` output folder: `readouts.csv` and `METHOD/{intensity,aolp,dolp}.npy` for
    /// each method present.
    pub fn load_folder(dir: &Path) -> anyhow::Result<Self> {
        let csv_path = dir.join("readouts.csv");
        let csv = std::fs::read_to_string(&csv_path).with_context(|| format!("cannot read {}", csv_path.display()))?;
        let mut times = Vec::new();
        for (n, line) in csv.lines().enumerate().skip(1) {
            let t = line
                .split(',')
                .nth(1)
                .and_then(|t| t.trim().parse::<i64>().ok())
                .with_context(|| format!("{}: line {}: expected index,t_us,...", csv_path.display(), n + 1))?;
            // The events column is optional (0 when absent).
            let events = line
                .split(',')
                .nth(2)
                .and_then(|e| e.trim().parse::<usize>().ok())
                .unwrap_or(0);
            times.push((t, events));
        }
        let mut methods = Vec::new();
        for m in Method::ALL {
            let sub = dir.join(m.name());
            if !sub.is_dir() {
                continue;
            }
            let stacks = ["intensity", "aolp", "dolp"].map(|q| read_stack(&sub.join(format!("{q}.npy"))));
            let [i, a, d] = stacks;
            let (i, a, d) = (i?, a?, d?);
            for (q, s) in [("intensity", &i), ("aolp", &a), ("dolp", &d)] {
                anyhow::ensure!(
                    s.frames == times.len() && (s.h, s.w) == (i.h, i.w),
                    "{}: {} frames of {}x{}, expected {} frames (readouts.csv) of {}x{}",
                    sub.join(format!("{q}.npy")).display(),
                    s.frames,
                    s.w,
                    s.h,
                    times.len(),
                    i.w,
                    i.h
                );
            }
            methods.push((m, i, a, d));
        }
        anyhow::ensure!(
            !methods.is_empty(),
            "{}: no method folder (frames, cf, e2p, arbiter)",
            dir.display()
        );
        // A weight stack, where the run wrote one: a frame per readout.
        let weight_stack = |name: &str| -> anyhow::Result<Option<_>> {
            let path = dir.join(format!("arbiter/{name}.npy"));
            if !path.is_file() {
                return Ok(None);
            }
            let s = read_stack(&path)?;
            anyhow::ensure!(
                s.frames == times.len(),
                "{}: {} frames, expected {} (readouts.csv)",
                path.display(),
                s.frames,
                times.len()
            );
            Ok(Some(s))
        };
        let weights = weight_stack("weight")?;
        // Every candidate's weight, when the run wrote them all (weight_frames.npy, ...).
        let mut planes = Vec::new();
        for name in crate::render::CANDIDATES {
            planes.extend(weight_stack(&format!("weight_{name}"))?);
        }
        // The fuser's candidates are the frames, the filter and E2P, and FireNet after them.
        let candidates = (planes.len() >= 3).then_some(planes);
        let mut t = Timeline::new(times.len());
        for (k, &(t_us, events)) in times.iter().enumerate() {
            let images = methods
                .iter()
                .map(|(m, i, a, d)| {
                    let (w, h) = (i.w, i.h);
                    let mut img = PolarizationImage::zeros(w, h);
                    img.intensity = i.frame(k).to_vec();
                    img.aolp = a.frame(k).to_vec();
                    img.dolp = d.frame(k).to_vec();
                    (*m, img)
                })
                .collect();
            t.push(Readout {
                index: k,
                t_us,
                images,
                events,
                tiles: (0, 0),
                arbiter_weights: weights.as_ref().map(|s| s.frame(k).to_vec()),
                candidate_weights: candidates
                    .as_ref()
                    .map(|c| c.iter().flat_map(|s| s.frame(k).iter().copied()).collect()),
            });
        }
        Ok(t)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn readout(k: usize) -> Readout {
        Readout {
            index: k,
            t_us: k as i64 * 1000,
            images: vec![(Method::Cf, PolarizationImage::zeros(2, 2))],
            events: 0,
            tiles: (0, 0),
            arbiter_weights: None,
            candidate_weights: None,
        }
    }

    #[test]
    fn keeps_the_newest_within_capacity() {
        let mut t = Timeline::new(3);
        assert_eq!(t.range(), None);
        for k in 0..5 {
            t.push(readout(k));
        }
        assert_eq!(t.range(), Some((2, 4)));
        assert!(t.get(1).is_none());
        assert_eq!(t.get(4).unwrap().t_us, 4000);
    }

    #[test]
    fn loads_what_fuse_writes_and_names_what_is_wrong() {
        let dir = tempfile::tempdir().unwrap();
        let sub = dir.path().join("cf");
        std::fs::create_dir_all(&sub).unwrap();
        for q in ["intensity", "aolp", "dolp"] {
            let mut w = polfuse_io::output::npy::NpyWriter::create(&sub.join(format!("{q}.npy")), 2, 3).unwrap();
            w.push(&[0.25; 6]).unwrap();
            w.push(&[0.5; 6]).unwrap();
            w.finish().unwrap();
        }
        std::fs::write(dir.path().join("readouts.csv"), "index,t_us\n0,100\n1,200\n").unwrap();
        let t = Timeline::load_folder(dir.path()).unwrap();
        assert_eq!(t.range(), Some((0, 1)));
        let r = t.get(1).unwrap();
        assert_eq!((r.t_us, r.images[0].0), (200, Method::Cf));
        assert_eq!(r.images[0].1.dolp, vec![0.5; 6]);
        assert!(r.candidate_weights.is_none(), "no weights in the folder");
        // The arbiter's weights per candidate, read into candidate-major planes.
        let arb = dir.path().join("arbiter");
        std::fs::create_dir_all(&arb).unwrap();
        for (c, name) in ["intensity", "aolp", "dolp", "weight_frames", "weight_cf", "weight_e2p"]
            .iter()
            .enumerate()
        {
            let mut w = polfuse_io::output::npy::NpyWriter::create(&arb.join(format!("{name}.npy")), 2, 3).unwrap();
            w.push(&[c as f32; 6]).unwrap();
            w.push(&[10.0 + c as f32; 6]).unwrap();
            w.finish().unwrap();
        }
        let t = Timeline::load_folder(dir.path()).unwrap();
        let w = t.get(1).unwrap().candidate_weights.clone().unwrap();
        assert_eq!(w, [vec![13.0; 6], vec![14.0; 6], vec![15.0; 6]].concat());
        std::fs::remove_dir_all(&arb).unwrap();
        std::fs::write(dir.path().join("readouts.csv"), "index,t_us\n0,100\n").unwrap();
        let e = Timeline::load_folder(dir.path()).err().unwrap().to_string();
        assert!(e.contains("intensity.npy") && e.contains("expected 1 frames"), "{e}");
        std::fs::write(dir.path().join("readouts.csv"), "index,t_us\n0,x\n").unwrap();
        let e = Timeline::load_folder(dir.path()).err().unwrap().to_string();
        assert!(e.contains("line 2"), "{e}");
    }
}
