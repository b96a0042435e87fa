//! `polfuse eval`: score a method on a recording with a protocol.

use super::filter_args::FilterArgs;
use super::reader_args::ReaderArgs;
use crate::eval::holdout::{self, HoldoutSettings};
use anyhow::Context;
use clap::{Args, ValueEnum};
use std::path::PathBuf;

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Protocol {
    /// Hold out every other frame and predict it (real data without ground truth; see cf.md).
    HoldoutFrames,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Method {
    /// The complementary filter (the baseline is always reported beside it).
    Cf,
}

/// Arguments of `polfuse eval`.
#[derive(Debug, Args)]
pub struct EvalArgs {
    /// Recording to evaluate on (default: the embedded sample).
    pub file: Option<PathBuf>,
    #[arg(long, value_enum, default_value = "holdout-frames")]
    pub protocol: Protocol,
    #[arg(long, value_enum, default_value = "cf")]
    pub method: Method,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub filter: FilterArgs,
    #[command(flatten)]
    pub reader: ReaderArgs,
}

/// Runs `polfuse eval`.
pub fn run(args: &EvalArgs) -> anyhow::Result<()> {
    let options = args.reader.options()?;
    let open = || -> anyhow::Result<Box<dyn polfuse_io::RecordingReader>> {
        Ok(match &args.file {
            Some(p) => polfuse_io::open(p, &options).with_context(|| format!("cannot open {}", p.display()))?,
            None => crate::sample::open(&options)?,
        })
    };
    let mosaic = open()?.info().mosaic;
    let (filter, calibrate) = args.filter.config(mosaic)?;
    let (Protocol::HoldoutFrames, Method::Cf) = (args.protocol, args.method);
    let settings = HoldoutSettings {
        filter,
        calibrate,
        ..Default::default()
    };
    let r = holdout::run(open, &settings)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&r)?);
    } else {
        println!(
            "protocol    holdout-frames ({} fed, {} held out and scored)",
            r.frames_fed, r.frames_evaluated
        );
        println!("cf error    {:.4} (mean |Δ ln| on changed pixels)", r.cf_error);
        println!("zoh error   {:.4}", r.zoh_error);
        println!("ratio       {:.3} (cf / zoh)", r.ratio);
        println!("thresholds  on {:?} off {:?}", r.thresholds_on, r.thresholds_off);
    }
    Ok(())
}
