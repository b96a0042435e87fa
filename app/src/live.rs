//! Live fusion for the viewer: a worker thread runs every method over a recording (`run_grid`) and
//! sends each readout to the interface as it is made.

use polfuse::cli::e2p_args::{E2pArgs, FireNetArgs};
use polfuse::cli::filter_args::FilterArgs;
use polfuse::cli::reader_args::ReaderArgs;
use polfuse_pipeline::fuse::{run_grid, Fuser, FuserConfig, Method, Readout};
use std::path::PathBuf;
use std::sync::mpsc::{channel, Receiver};

/// What the worker reports.
pub enum Message {
    Readout(Box<Readout>),
    /// The recording is done, after this many readouts.
    Done(usize),
    Failed(String),
}

/// Starts fusing `file` (or the embedded sample) in the background, with the filter settings of
/// `filter` (`--thresholds auto|auto-pixel` calibrates on the recording first); `wake` is called after
/// each message (to repaint the interface). The worker stops when the receiver is dropped.
pub fn start(
    file: Option<PathBuf>,
    reader: ReaderArgs,
    e2p: E2pArgs,
    firenet: FireNetArgs,
    filter: FilterArgs,
    every_us: i64,
    wake: impl Fn() + Send + 'static,
) -> Receiver<Message> {
    let (tx, rx) = channel();
    std::thread::spawn(move || {
        let run = || -> anyhow::Result<usize> {
            let r = reader.open(file.as_deref())?;
            let info = r.info().clone();
            let cf = filter.config_for(info.mosaic, || reader.open(file.as_deref()))?;
            let firenet = firenet.load(info.mosaic, info.geometry, e2p.kernels()?)?;
            let mut methods = Method::DEFAULT.to_vec();
            if firenet.is_some() {
                methods.push(Method::FireNet);
            }
            let config = FuserConfig {
                methods,
                filter: cf,
                e2p: Some(e2p.e2p()?),
                firenet,
                ..FuserConfig::default()
            };
            let mut fuser = Fuser::new(info.geometry, info.mosaic, config)?;
            let mut rec = polfuse_io::format::Recording::new(r);
            run_grid(&mut rec, &mut fuser, every_us, None, None, None, |readout, _, _| {
                tx.send(Message::Readout(Box::new(readout)))
                    .map_err(|_| anyhow::anyhow!("the viewer closed"))?;
                wake();
                Ok(())
            })
        };
        let msg = match run() {
            Ok(n) => Message::Done(n),
            Err(e) => Message::Failed(format!("{e:#}")),
        };
        let _ = tx.send(msg);
        wake();
    });
    rx
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Flags {
        #[command(flatten)]
        reader: ReaderArgs,
        #[command(flatten)]
        e2p: E2pArgs,
        #[command(flatten)]
        firenet: FireNetArgs,
        #[command(flatten)]
        filter: FilterArgs,
    }

    #[test]
    fn the_worker_fuses_the_embedded_sample_and_says_when_it_is_done() {
        let f = Flags::parse_from(["test"]);
        let rx = start(None, f.reader, f.e2p, f.firenet, f.filter, 100_000, || {});
        let (mut readouts, mut done) = (Vec::new(), None);
        for m in rx.iter() {
            match m {
                Message::Readout(r) => readouts.push(*r),
                Message::Done(n) => done = Some(n),
                Message::Failed(e) => panic!("{e}"),
            }
        }
        assert_eq!(done, Some(readouts.len()));
        assert!(readouts.len() >= 19, "2 s at 100 ms: {}", readouts.len());
        let names: Vec<String> = readouts[0].images.iter().map(|(m, _)| m.to_string()).collect();
        assert_eq!(names, ["frames", "cf", "e2p", "arbiter"]);
        assert!(readouts
            .windows(2)
            .all(|w| w[1].t_us > w[0].t_us && w[1].index == w[0].index + 1));
    }

    #[test]
    fn a_missing_recording_is_reported_not_a_panic() {
        let f = Flags::parse_from(["test"]);
        let rx = start(
            Some("/nonexistent/x.aedat4".into()),
            f.reader,
            f.e2p,
            f.firenet,
            f.filter,
            50_000,
            || {},
        );
        match rx.recv().unwrap() {
            Message::Failed(e) => assert!(e.contains("/nonexistent/x.aedat4"), "{e}"),
            _ => panic!("expected a failure"),
        }
    }

    /// The filter's estimate at one readout, with these command-line flags.
    fn cf_at(flags: &[&str], k: usize) -> Vec<f32> {
        let f = Flags::parse_from(std::iter::once("test").chain(flags.iter().copied()));
        let rx = start(None, f.reader, f.e2p, f.firenet, f.filter, 100_000, || {});
        for m in rx.iter() {
            match m {
                Message::Readout(r) if r.index == k => {
                    let (_, img) = r.images.iter().find(|(m, _)| *m == Method::Cf).expect("cf");
                    return img.intensity.clone();
                }
                Message::Failed(e) => panic!("{e}"),
                _ => {}
            }
        }
        panic!("no readout {k}")
    }

    #[test]
    fn the_filter_flags_reach_the_worker() {
        // Without events (c → 0) the filter only follows the frames; with calibrated thresholds the
        // events move it between frames.
        let plain = cf_at(&["--thresholds", "1e-9"], 10);
        let calibrated = cf_at(&["--thresholds", "auto"], 10);
        let changed = plain
            .iter()
            .zip(&calibrated)
            .filter(|(a, b)| (*a - *b).abs() > 1e-3)
            .count();
        assert!(changed > 100, "{changed} macro-pixels differ");
    }
}
