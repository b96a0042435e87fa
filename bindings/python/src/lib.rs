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

fn error(e: impl Into<anyhow::Error>) -> PyErr {
    PolfuseError::new_err(format!("{:#}", e.into()))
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
            polfuse::fuse::run::<anyhow::Error>(
                &mut rec,
                &mut s.fuser,
                s.readouts.clone(),
                a.seconds,
                None,
                |r, _, _| {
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
                },
            )?;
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

/// Reads a recording (the embedded sample without `path`) into memory, in time order: a dict with
/// `events` (`t` int64 µs, `x`, `y` uint16, `p` bool), `frames` (a list of dicts: `pixels` uint16
/// H x W, `exposure_start_us`, `exposure_end_us`, `t_us`, `bit_depth`), `width`, `height` and `mosaic`.
/// `seconds` stops after that much of the recording.
#[pyfunction]
#[pyo3(signature = (path=None, seconds=None, options=Vec::new()))]
fn read(py: Python<'_>, path: Option<PathBuf>, seconds: Option<f64>, options: Vec<String>) -> PyResult<Py<PyDict>> {
    let mut args = vec!["info".to_string()];
    args.extend(path_arg(path));
    args.extend(options);
    let Command::Info(a) = command(args)? else {
        unreachable!("parsed as info")
    };
    let (events, frames, info) = py
        .detach(|| -> anyhow::Result<_> {
            let mut r = a.reader.open(a.file.as_deref())?;
            let info = r.info().clone();
            let (mut events, mut frames) = (polfuse::io::EventBatch::new(), Vec::new());
            let mut stop = None;
            while let Some(item) = r.next_item()? {
                let Some(t) = item.first_t() else { continue };
                let stop =
                    *stop.get_or_insert_with(|| seconds.map_or(i64::MAX, |s| t.saturating_add((s * 1e6) as i64)));
                match item {
                    polfuse::io::Item::Events(mut b) => {
                        let head = b.split_before(stop);
                        events.extend_from(&head);
                        if !b.is_empty() {
                            break;
                        }
                    }
                    polfuse::io::Item::Frame(f) if f.timestamp_us < stop => frames.push(f),
                    polfuse::io::Item::Frame(_) => break,
                    polfuse::io::Item::Truth(_) => {}
                }
            }
            Ok((events, frames, info))
        })
        .map_err(error)?;
    let out = PyDict::new(py);
    let ev = PyDict::new(py);
    ev.set_item("t", events.t.into_pyarray(py))?;
    ev.set_item("x", events.x.into_pyarray(py))?;
    ev.set_item("y", events.y.into_pyarray(py))?;
    ev.set_item("p", events.polarity.into_pyarray(py))?;
    out.set_item("events", ev)?;
    let list = pyo3::types::PyList::empty(py);
    for f in frames {
        let d = PyDict::new(py);
        let (w, h) = (f.width as usize, f.height as usize);
        d.set_item("pixels", f.pixels.into_pyarray(py).reshape([h, w])?)?;
        d.set_item("exposure_start_us", f.exposure_start_us)?;
        d.set_item("exposure_end_us", f.exposure_end_us)?;
        d.set_item("t_us", f.timestamp_us)?;
        d.set_item("bit_depth", f.bit_depth)?;
        list.append(d)?;
    }
    out.set_item("frames", list)?;
    out.set_item("width", info.geometry.width)?;
    out.set_item("height", info.geometry.height)?;
    out.set_item("mosaic", info.mosaic.to_string())?;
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

/// A streaming fuser: feed events and frames in time order, read every method out at any time.
/// `options` are `polfuse fuse` flags (filter, E2P, arbiter settings); thresholds must be numbers or
/// a file here, since `auto` calibrates on a whole recording.
#[pyclass(unsendable, subclass)]
struct Fuser {
    inner: polfuse::fuse::Fuser,
    methods: Vec<&'static str>,
    geometry: polfuse::io::SensorGeometry,
}

#[pymethods]
impl Fuser {
    #[new]
    #[pyo3(signature = (width=346, height=260, mosaic="e2p", methods=None, options=Vec::new()))]
    fn new(
        width: u16,
        height: u16,
        mosaic: &str,
        methods: Option<Vec<String>>,
        options: Vec<String>,
    ) -> PyResult<Self> {
        let mut args = vec!["fuse".to_string(), "-o".into(), "unused".into()];
        if let Some(m) = methods {
            args.extend(["--method".into(), m.join(",")]);
        }
        args.extend(options);
        let Command::Fuse(a) = command(args)? else {
            unreachable!("parsed as fuse")
        };
        let mosaic: polfuse::io::MosaicLayout = mosaic
            .parse()
            .map_err(|e: polfuse::io::Error| PolfuseError::new_err(e.to_string()))?;
        let geometry = polfuse::io::SensorGeometry { width, height };
        let (cf, auto) = a.filter.config_streaming(mosaic).map_err(error)?;
        if auto.is_some() {
            return Err(PolfuseError::new_err(
                "--thresholds auto calibrates on a whole recording: give numbers or a thresholds file \
                 (`polfuse calibrate`) to a streaming Fuser",
            ));
        }
        let (inner, methods, _) = polfuse::cli::fuse::build_fuser(&a, geometry, mosaic, cf).map_err(error)?;
        Ok(Self {
            inner,
            methods: methods.iter().map(|m| m.name()).collect(),
            geometry,
        })
    }

    /// The methods read out, in order.
    #[getter]
    fn methods(&self) -> Vec<&'static str> {
        self.methods.clone()
    }

    /// Events in time order, after everything fed so far: timestamps (µs, int64), x, y (uint16) and
    /// polarity (bool, True = ON).
    fn events(
        &mut self,
        t: numpy::PyReadonlyArray1<'_, i64>,
        x: numpy::PyReadonlyArray1<'_, u16>,
        y: numpy::PyReadonlyArray1<'_, u16>,
        polarity: numpy::PyReadonlyArray1<'_, bool>,
    ) -> PyResult<()> {
        let (t, x, y, p) = (t.as_slice()?, x.as_slice()?, y.as_slice()?, polarity.as_slice()?);
        if x.len() != t.len() || y.len() != t.len() || p.len() != t.len() {
            return Err(PolfuseError::new_err(format!(
                "events: {} timestamps, {} x, {} y, {} polarities",
                t.len(),
                x.len(),
                y.len(),
                p.len()
            )));
        }
        let b = polfuse::io::EventBatch {
            t: t.to_vec(),
            x: x.to_vec(),
            y: y.to_vec(),
            polarity: p.to_vec(),
        };
        if !b.is_time_ordered() {
            return Err(PolfuseError::new_err("events: timestamps go back in time"));
        }
        self.inner.events(&b).map_err(error)
    }

    /// An APS frame (uint16, height x width, values below 2^bit_depth) exposed over
    /// [exposure_start_us, exposure_end_us] (stamped at the middle), after the events up to then.
    #[pyo3(signature = (pixels, exposure_start_us, exposure_end_us, bit_depth=10))]
    fn frame(
        &mut self,
        pixels: numpy::PyReadonlyArray2<'_, u16>,
        exposure_start_us: i64,
        exposure_end_us: i64,
        bit_depth: u8,
    ) -> PyResult<()> {
        let view = pixels.as_array();
        let (h, w) = (view.nrows(), view.ncols());
        let g = self.geometry;
        if (w, h) != (g.width as usize, g.height as usize) {
            return Err(PolfuseError::new_err(format!(
                "frame of {w}x{h} for a {}x{} sensor",
                g.width, g.height
            )));
        }
        let px = view.iter().copied().collect();
        let f = polfuse::io::Frame::new(g.width, g.height, bit_depth, exposure_start_us, exposure_end_us, px)
            .map_err(|e| PolfuseError::new_err(e.to_string()))?;
        self.inner.frame(f).map_err(error)
    }

    /// Every method's estimate at `t_us` (after what was fed), as a dict of method to a dict of
    /// `intensity`, `aolp` (radians) and `dolp` (float32, H/2 x W/2); empty before the first frame when a
    /// method needs frames. With `step`, the networks first take the events since their last step.
    #[pyo3(signature = (t_us, step=true))]
    fn readout<'py>(&mut self, py: Python<'py>, t_us: i64, step: bool) -> PyResult<Bound<'py, PyDict>> {
        let r = self.inner.readout(t_us, step).map_err(error)?;
        let (mw, mh) = self.geometry.macro_size();
        let out = PyDict::new(py);
        for (m, img) in r.images {
            let d = PyDict::new(py);
            d.set_item("intensity", img.intensity.into_pyarray(py).reshape([mh, mw])?)?;
            d.set_item("aolp", img.aolp.into_pyarray(py).reshape([mh, mw])?)?;
            d.set_item("dolp", img.dolp.into_pyarray(py).reshape([mh, mw])?)?;
            out.set_item(m.name(), d)?;
        }
        if let Some(w) = r.candidate_weights {
            let d = PyDict::new(py);
            for (c, plane) in self.inner.arbiter_candidates().iter().zip(w.chunks_exact(mw * mh)) {
                d.set_item(c.name(), plane.to_vec().into_pyarray(py).reshape([mh, mw])?)?;
            }
            out.set_item("arbiter_weights", d)?;
        }
        Ok(out)
    }
}

#[pymodule]
fn _polfuse(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("PolfuseError", m.py().get_type::<PolfuseError>())?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add_function(wrap_pyfunction!(info, m)?)?;
    m.add_function(wrap_pyfunction!(fuse, m)?)?;
    m.add_function(wrap_pyfunction!(simulate, m)?)?;
    m.add_function(wrap_pyfunction!(read, m)?)?;
    m.add_class::<Fuser>()?;
    Ok(())
}
