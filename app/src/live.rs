//! Live fusion for the viewer: a worker thread runs every method over a recording (`run_grid`) and
//! sends each readout to the interface as it is made.

use polfuse::cli::e2p_args::{E2pArgs, FireNetArgs};
use polfuse::cli::reader_args::ReaderArgs;
use polfuse::fuse::{run_grid, Fuser, Method, Readout};
use polfuse_fusion::{ArbiterConfig, CfConfig};
use std::path::PathBuf;
use std::sync::mpsc::{channel, Receiver};

/// What the worker reports.
pub enum Message {
    Readout(Box<Readout>),
    /// The recording is done, after this many readouts.
    Done(usize),
    Failed(String),
}

/// Starts fusing `file` (or the embedded sample) in the background; `wake` is called after each message
/// (to repaint the interface). The worker stops when the receiver is dropped.
pub fn start(
    file: Option<PathBuf>,
    reader: ReaderArgs,
    e2p: E2pArgs,
    firenet: FireNetArgs,
    every_us: i64,
    wake: impl Fn() + Send + 'static,
) -> Receiver<Message> {
    let (tx, rx) = channel();
    std::thread::spawn(move || {
        let run = || -> anyhow::Result<usize> {
            let r = reader.open(file.as_deref())?;
            let info = r.info().clone();
            let cf = CfConfig {
                mosaic: info.mosaic,
                ..CfConfig::default()
            };
            let firenet = firenet.load(info.mosaic)?;
            let mut methods = Method::DEFAULT.to_vec();
            if firenet.is_some() {
                methods.push(Method::FireNet);
            }
            let mut fuser = Fuser::new(
                info.geometry,
                info.mosaic,
                &methods,
                cf,
                Some(e2p.e2p()?),
                firenet,
                ArbiterConfig::default(),
            )?;
            let mut rec = polfuse_io::format::Recording::new(r);
            run_grid(&mut rec, &mut fuser, every_us, None, None, |readout, _, _| {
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
