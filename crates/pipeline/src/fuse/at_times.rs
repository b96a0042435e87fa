//! A whole recording through a [`Fuser`] read out at given times (for example the timestamps of a
//! ground truth kept elsewhere), resumable from a checkpoint: the readout at t comes after every event
//! and frame before t and before anything at or after t, so that a frame at t is predicted, not copied.

use super::grid::emit_readout;
use super::{Fuser, GridState, Readout};
use polfuse_io::format::Recording;
use polfuse_io::Item;

/// Feeds a whole recording to `fuser` and reads it out at every time of `times` (increasing) that
/// the recording reaches (and, with `seconds`, that lies within that much of its first item); times
/// after its last item are not read out. Readouts with images go to
/// `on`, numbered from 0 (a time before the first frame, where a method needs frames, gives none),
/// with the state to checkpoint (`at` the readout's time, `next` its position in `times`). With
/// `resume` the recording is sought to that readout and the run goes on from there. Returns how many
/// readouts there were in all.
pub fn run_at_times<E: From<crate::Error>>(
    rec: &mut Recording,
    fuser: &mut Fuser,
    times: &[i64],
    seconds: Option<f64>,
    resume: Option<GridState>,
    mut on: impl FnMut(Readout, &Fuser, &GridState) -> Result<(), E>,
) -> Result<usize, E> {
    if let Some(k) = (1..times.len()).find(|&k| times[k] <= times[k - 1]) {
        crate::bail!(
            "readout times must increase: {} µs (line {}) after {} µs",
            times[k],
            k + 1,
            times[k - 1]
        );
    }
    let mut written = resume.map_or(0, |g| g.written);
    let mut next = resume.map_or(0, |g| g.next.max(0) as usize);
    let mut end = resume.map(|g| g.end);
    if let Some(g) = resume {
        rec.seek(g.at).map_err(crate::Error::from)?;
    }
    let mut emit = |fuser: &mut Fuser, k: usize, stop: i64| {
        emit_readout(fuser, times[k], k as i64 + 1, stop, &mut written, &mut on)
    };
    let stop_after = |t0: i64| seconds.map_or(i64::MAX, |s| t0.saturating_add((s * 1e6) as i64));
    while let Some(item) = rec.next_item().map_err(crate::Error::from)? {
        let Some(t0) = item.first_t() else { continue };
        let stop = *end.get_or_insert_with(|| stop_after(t0));
        let times = &times[..times.partition_point(|&t| t < stop)];
        if next >= times.len() {
            break;
        }
        match item {
            Item::Events(mut b) => {
                while next < times.len() && b.last_t().is_some_and(|t| t >= times[next]) {
                    let head = b.split_before(times[next]);
                    fuser.events(&head)?;
                    emit(fuser, next, stop)?;
                    next += 1;
                }
                fuser.events(&b)?;
            }
            Item::Frame(f) => {
                while next < times.len() && f.timestamp_us >= times[next] {
                    emit(fuser, next, stop)?;
                    next += 1;
                }
                fuser.frame(f)?;
            }
            _ => {}
        }
    }
    Ok(written)
}
