//! A whole recording through a [`Fuser`] on a regular readout grid, resumable from a checkpoint.

use super::{Fuser, Readout};
use polfuse_io::format::Recording;
use polfuse_io::output::snapshot::{SnapshotReader, SnapshotWriter};
use polfuse_io::Item;

/// Where a grid run stands after a readout: enough to continue it from a checkpoint.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct GridState {
    /// The readout just made (everything before it has been fed, nothing at or after it).
    pub at: i64,
    /// The next readout time.
    pub next: i64,
    /// The end of the run (exclusive), µs.
    pub end: i64,
    /// Readouts with images so far.
    pub written: usize,
}

impl GridState {
    /// Writes the state for a checkpoint.
    pub fn save(&self, w: &mut SnapshotWriter) {
        for v in [self.at, self.next, self.end, self.written as i64] {
            w.i64(v);
        }
    }

    /// Reads what [`GridState::save`] wrote.
    pub fn restore(r: &mut SnapshotReader) -> polfuse_io::Result<Self> {
        Ok(Self {
            at: r.i64()?,
            next: r.i64()?,
            end: r.i64()?,
            written: r.i64()?.max(0) as usize,
        })
    }
}

/// The grid's first readout for a recording whose first item is at `t0`: `t0 + every_us`, or with a
/// `start` the first time start + k·every_us (k any integer) at or after `t0`.
fn first_readout(t0: i64, every_us: i64, start: Option<i64>) -> i64 {
    match start {
        None => t0.saturating_add(every_us),
        Some(s) if s >= t0 => s,
        // t0 > s here: whole intervals from s to the first grid time at or after t0.
        Some(s) => s + ((t0 - s) as u64).div_ceil(every_us.max(1) as u64) as i64 * every_us,
    }
}

/// Reads `fuser` out at `t` (the networks stepping); a readout with images goes to `on`, numbered
/// `*written` (then counted), with the state to checkpoint (`next` and `end` as the run keeps them).
pub(super) fn emit_readout<E: From<crate::Error>>(
    fuser: &mut Fuser,
    t: i64,
    next: i64,
    end: i64,
    written: &mut usize,
    on: &mut impl FnMut(Readout, &Fuser, &GridState) -> Result<(), E>,
) -> Result<(), E> {
    let mut r = fuser.readout(t, true)?;
    if r.images.is_empty() {
        return Ok(());
    }
    r.index = *written;
    *written += 1;
    let state = GridState {
        at: t,
        next,
        end,
        written: *written,
    };
    on(r, fuser, &state)
}

/// Feeds a whole recording to `fuser` in time order and reads it out every `every_us` from the first
/// item on (or on the grid through `start_us`, from the first item on), plus once at the last item
/// when anything came after the last grid time; stops after
/// `seconds` of recording when given. Readouts with images (after the first frame where a method needs
/// frames) go to `on`, numbered from 0, with the fuser and the grid state (for checkpoints). With
/// `resume` (a state saved by an earlier run, the fuser restored to it) the recording is sought to
/// that readout and the run goes on from there. Returns how many readouts there were in all.
///
/// The callback's error type is the caller's: anything a pipeline [`Error`](crate::Error) converts
/// into (the pipeline's own, `anyhow::Error`, `Box<dyn Error>`, ...).
///
/// ```
/// use polfuse_io::format::{ReaderOptions, Recording};
/// use polfuse_pipeline::fuse::{run_grid, Fuser, FuserConfig, Method};
///
/// // The embedded sample, fused by the frames and the filter every 50 ms for 0.3 s.
/// let reader = polfuse_pipeline::sample::open(&ReaderOptions::default())?;
/// let (g, mosaic) = (reader.info().geometry, reader.info().mosaic);
/// let mut fuser = Fuser::new(g, mosaic, FuserConfig::default())?;
/// let mut dolp = Vec::new();
/// let mut rec = Recording::new(reader);
/// let n = run_grid(&mut rec, &mut fuser, 50_000, None, Some(0.3), None, |r, _, _| {
///     let (method, cf) = &r.images[1];
///     assert_eq!(*method, Method::Cf);
///     dolp.push(cf.dolp.iter().sum::<f32>() / cf.dolp.len() as f32);
///     Ok::<_, polfuse_pipeline::Error>(())
/// })?;
/// assert!(n > 0 && n == dolp.len());
/// assert!(dolp.iter().all(|d| (0.0..=1.0).contains(d)));
/// # Ok::<(), polfuse_pipeline::Error>(())
/// ```
pub fn run_grid<E: From<crate::Error>>(
    rec: &mut Recording,
    fuser: &mut Fuser,
    every_us: i64,
    start_us: Option<i64>,
    seconds: Option<f64>,
    resume: Option<GridState>,
    mut on: impl FnMut(Readout, &Fuser, &GridState) -> Result<(), E>,
) -> Result<usize, E> {
    crate::ensure!(every_us > 0, "the readout interval must be positive, not {every_us} µs");
    let mut written = resume.map_or(0, |g| g.written);
    let (mut next, mut end) = (resume.map(|g| g.next), resume.map(|g| g.end));
    if let Some(g) = resume {
        rec.seek(g.at).map_err(crate::Error::from)?;
    }
    let mut emit =
        |fuser: &mut Fuser, t: i64, end: i64| emit_readout(fuser, t, t + every_us, end, &mut written, &mut on);
    let mut pending = false;
    let mut last_t = i64::MIN;
    let stop_after = |t0: i64| seconds.map_or(i64::MAX, |s| t0.saturating_add((s * 1e6) as i64));
    'items: while let Some(item) = rec.next_item().map_err(crate::Error::from)? {
        match item {
            Item::Events(mut b) => {
                let Some(t0) = b.first_t() else { continue };
                let stop = *end.get_or_insert_with(|| stop_after(t0));
                while !b.is_empty() {
                    let nt = *next.get_or_insert_with(|| first_readout(t0, every_us, start_us));
                    let head = b.split_before(nt.min(stop));
                    if let Some(t) = head.last_t() {
                        (last_t, pending) = (t, true);
                    }
                    fuser.events(&head)?;
                    if b.is_empty() {
                        break;
                    }
                    if b.first_t().is_some_and(|t| t >= stop) {
                        break 'items;
                    }
                    emit(fuser, nt, stop)?;
                    (next, pending) = (Some(nt + every_us), false);
                }
            }
            Item::Frame(f) => {
                let t = f.timestamp_us;
                let stop = *end.get_or_insert_with(|| stop_after(t));
                if t >= stop {
                    break;
                }
                let mut nt = *next.get_or_insert_with(|| first_readout(t, every_us, start_us));
                while t >= nt {
                    emit(fuser, nt, stop)?;
                    nt += every_us;
                }
                next = Some(nt);
                fuser.frame(f)?;
                (last_t, pending) = (t, true);
            }
            _ => {}
        }
    }
    if pending {
        emit(fuser, last_t, end.unwrap_or(i64::MAX))?;
    }
    Ok(written)
}
