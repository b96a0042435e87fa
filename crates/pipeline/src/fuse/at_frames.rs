//! A whole recording through a [`Fuser`] read out at every frame's timestamp, resumable from a
//! checkpoint: the readout at frame k comes after every event before it and before the fuser takes
//! frame k, so each method predicts that frame from what came before (the frame baseline is then frame
//! k − 1), and a network steps once per frame interval, on the events between frames (the E2P paper's
//! windows). This is how `eval FILE --protocol truth` scores a recording's truth, which E2PD stores at
//! the frame times.

use super::grid::emit_readout;
use super::{Fuser, GridState, Readout};
use polfuse_io::format::Recording;
use polfuse_io::{EventBatch, Item};

/// Feeds a whole recording to `fuser` in time order and reads it out at every frame's timestamp
/// (see the module documentation); stops after `seconds` of recording when given. Readouts with images
/// (from the second frame where a method needs frames) go to `on`, numbered from 0, with the fuser and
/// the state to checkpoint (`at` the frame's time; `next` is unused). With `resume` the recording is
/// sought to that readout and the run goes on from there. Returns how many readouts there were in all.
pub fn run_at_frames<E: From<crate::Error>>(
    rec: &mut Recording,
    fuser: &mut Fuser,
    seconds: Option<f64>,
    resume: Option<GridState>,
    mut on: impl FnMut(Readout, &Fuser, &GridState) -> Result<(), E>,
) -> Result<usize, E> {
    let mut written = resume.map_or(0, |g| g.written);
    let mut end = resume.map(|g| g.end);
    // The readout at this frame was made before the checkpoint: the frame is taken, not read out again.
    let mut done_at = resume.map(|g| g.at);
    if let Some(g) = resume {
        rec.seek(g.at).map_err(crate::Error::from)?;
    }
    let stop_after = |t0: i64| seconds.map_or(i64::MAX, |s| t0.saturating_add((s * 1e6) as i64));
    // Events at the newest time seen wait for the next item: a frame at that time is read out before
    // them, so that a readout has everything before its time and nothing at or after it.
    let mut held = EventBatch::new();
    while let Some(item) = rec.next_item().map_err(crate::Error::from)? {
        match item {
            Item::Events(mut b) => {
                let Some(t0) = b.first_t() else { continue };
                let stop = *end.get_or_insert_with(|| stop_after(t0));
                if t0 >= stop {
                    break;
                }
                fuser.events(&held)?;
                let last = b.last_t().expect("not empty");
                let head = b.split_before(last);
                fuser.events(&head)?;
                held = b;
            }
            Item::Frame(f) => {
                let t = f.timestamp_us;
                let stop = *end.get_or_insert_with(|| stop_after(t));
                if t >= stop {
                    break;
                }
                let before = held.split_before(t);
                fuser.events(&before)?;
                if done_at.take() != Some(t) {
                    emit_readout(fuser, t, t, stop, &mut written, &mut on)?;
                }
                fuser.events(&held)?;
                held.clear();
                fuser.frame(f)?;
            }
            _ => {}
        }
    }
    Ok(written)
}
