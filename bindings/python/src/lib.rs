//! The `polfuse` Python module: `info`, `fuse` and `simulate` over the same code as the command line.
//! Settings are the command line's flags (`options=["--thresholds", "auto"]`), parsed by the same
//! definitions, so that a result from Python and one from `polfuse fuse` are made by the same run.
//! Images come back as NumPy arrays that own the buffers they were computed in (no copy).

use clap::Parser;
use numpy::{IntoPyArray, PyArrayMethods};
use polfuse::cli::{Cli, Command};
use polfuse::io::format::Recording;
use pyo3::exceptions::PyException;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::path::PathBuf;

pyo3::create_exception!(
    polfuse,
    PolfuseError,
    PyException,
    "An error of polfuse, with the message its command line prints."
);

fn error(e: anyhow::Error) -> PyErr {
    PolfuseError::new_err(format!("{e:#}"))
}

/// Parses a polfuse command line (without the program name).
fn command(args: Vec<String>) -> PyResult<Command> {
    let argv = std::iter::once("polfuse".to_string()).chain(args);
    Cli::try_parse_from(argv)
        .map(|c| c.command)
        .map_err(|e| PolfuseError::new_err(e.to_string()))
}

fn path_arg(path: Option<PathBuf>) -> Vec<String> {
    path.map(|p| p.display().to_string()).into_iter().collect()
}

/// Describes a recording as `polfuse info --json` does (the embedded sample without `path`).
#[pyfunction]
#[pyo3(signature = (path=None, options=Vec::new()))]
fn info(py: Python<'_>, path: Option<PathBuf>, options: Vec<String>) -> PyResult<Py<PyAny>> {
    let mut args = vec!["info".to_string()];
    args.extend(path_arg(path));
    args.extend(options);
    let Command::Info(a) = command(args)? else {
        unreachable!("parsed as info")
    };
    let json = py
        .detach(|| -> anyhow::Result<String> {
            let mut reader = a.reader.open(a.file.as_deref())?;
            let summary = polfuse::io::summary::summarize(reader.as_mut(), |_| {})?;
            Ok(polfuse::cli::info::to_json(reader.info(), &summary).to_string())
        })
        .map_err(error)?;
    Ok(py.import("json")?.call_method1("loads", (json,))?.unbind())
}

/// Fuses a recording (the embedded sample without `path`) as `polfuse fuse` does and returns a dict:
/// `t_us` (int64, the readout times; `every_ms=None` reads out at every frame), per method a dict of `intensity`, `aolp` (radians) and `dolp`
/// (float32, readouts x H/2 x W/2), and with the arbiter `arbiter_weights` (per candidate, the same
/// shape). `options` are further `polfuse fuse` flags, for example `["--thresholds", "auto"]`.
#[pyfunction]
#[pyo3(signature = (path=None, every_ms=Some(50.0), methods=None, seconds=None, options=Vec::new()))]
fn fuse(
    py: Python<'_>,
    path: Option<PathBuf>,
    every_ms: Option<f64>,
    methods: Option<Vec<String>>,
    seconds: Option<f64>,
    options: Vec<String>,
) -> PyResult<Py<PyDict>> {
    // The output folder is required by the command line's definition; nothing is written to it.
    let mut args = vec!["fuse".to_string(), "-o".into(), "unused".into()];
    args.extend(path_arg(path));
    // None: at every frame's timestamp (`--every frames`).
    let every = every_ms.map_or("frames".to_string(), |ms| format!("{}us", (ms * 1000.0).round() as i64));
    args.extend(["--every".into(), every]);
    if let Some(m) = methods {
        args.extend(["--method".into(), m.join(",")]);
    }
    if let Some(s) = seconds {
        args.extend(["--seconds".into(), s.to_string()]);
    }
    args.extend(options);
    let Command::Fuse(a) = command(args)? else {
        unreachable!("parsed as fuse")
    };
    let run = py
        .detach(|| -> anyhow::Result<_> {
            let mut s = polfuse::cli::fuse::setup(&a)?;
            let k = s.methods.len();
            let mut images: Vec<[Vec<f32>; 3]> = (0..k).map(|_| Default::default()).collect();
            let n_cand = s.fuser.arbiter_candidates().len();
            let mut weights: Vec<Vec<f32>> = vec![Vec::new(); n_cand];
            let mut times = Vec::new();
            let mut rec = Recording::new(s.reader);
            let plane = (s.info.geometry.width as usize / 2) * (s.info.geometry.height as usize / 2);
            polfuse::fuse::run(&mut rec, &mut s.fuser, s.readouts, a.seconds, None, |r, _, _| {
                times.push(r.t_us);
                for ((_, img), out) in r.images.iter().zip(images.iter_mut()) {
                    out[0].extend_from_slice(&img.intensity);
                    out[1].extend_from_slice(&img.aolp);
                    out[2].extend_from_slice(&img.dolp);
                }
                if let Some(w) = &r.candidate_weights {
                    for (out, p) in weights.iter_mut().zip(w.chunks_exact(plane)) {
                        out.extend_from_slice(p);
                    }
                }
                Ok(())
            })?;
            anyhow::ensure!(!times.is_empty(), "{}: no readout", s.info.path.display());
            let names: Vec<&'static str> = s.methods.iter().map(|m| m.name()).collect();
            let cands: Vec<&'static str> = s.fuser.arbiter_candidates().iter().map(|c| c.name()).collect();
            let (mw, mh) = (s.info.geometry.width as usize / 2, s.info.geometry.height as usize / 2);
            Ok((times, names, images, cands, weights, (mh, mw)))
        })
        .map_err(error)?;
    let (times, names, images, cands, weights, (mh, mw)) = run;
    let f = times.len();
    let out = PyDict::new(py);
    out.set_item("t_us", times.into_pyarray(py))?;
    let stack = |v: Vec<f32>| v.into_pyarray(py).reshape([f, mh, mw]);
    for (name, [i, a, d]) in names.into_iter().zip(images) {
        let m = PyDict::new(py);
        m.set_item("intensity", stack(i)?)?;
        m.set_item("aolp", stack(a)?)?;
        m.set_item("dolp", stack(d)?)?;
        out.set_item(name, m)?;
    }
    if !cands.is_empty() {
        let w = PyDict::new(py);
        for (name, v) in cands.into_iter().zip(weights) {
            w.set_item(name, stack(v)?)?;
        }
        out.set_item("arbiter_weights", w)?;
    }
    Ok(out.unbind())
}

/// Simulates a PDAVIS recording of a preset (`polfuse simulate --list` names them) into `out`
/// (`.aedat4`, or `.h5` in the E2PD layout with ground truth), as `polfuse simulate` does.
#[pyfunction]
#[pyo3(signature = (scene, out, seconds=1.0, seed=0, options=Vec::new()))]
fn simulate(
    py: Python<'_>,
    scene: String,
    out: PathBuf,
    seconds: f64,
    seed: u64,
    options: Vec<String>,
) -> PyResult<()> {
    let mut args = vec![
        "simulate".to_string(),
        "--scene".into(),
        scene,
        "--out".into(),
        out.display().to_string(),
        "--seconds".into(),
        seconds.to_string(),
        "--seed".into(),
        seed.to_string(),
    ];
    args.extend(options);
    let Command::Simulate(a) = command(args)? else {
        unreachable!("parsed as simulate")
    };
    py.detach(|| polfuse::cli::simulate::run(&a)).map_err(error)
}

#[pymodule]
fn _polfuse(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("PolfuseError", m.py().get_type::<PolfuseError>())?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add_function(wrap_pyfunction!(info, m)?)?;
    m.add_function(wrap_pyfunction!(fuse, m)?)?;
    m.add_function(wrap_pyfunction!(simulate, m)?)?;
    Ok(())
}
