//! `polfuse export` end to end: the PNGs of a `fuse` folder (one set per method) and of a
//! `reconstruct`-style folder, bare (pixels against the stacks) and labelled (the same pixels
//! enlarged under captions, with a legend), the GIF of the side by side over time, and clear errors
//! for folders without stacks, stacks of different shapes and videos polfuse cannot write.

use polfuse_io::output::npy::{read_stack, NpyWriter};
use polfuse_io::polarization::{aolp_to_unit, unit_to_u8};
use polfuse_io::testing::read_png_rgb;
use std::path::Path;
use std::process::Command;

fn polfuse(args: &[&str], dir: &Path) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_polfuse"))
        .args(args)
        .arg(dir)
        .output()
        .unwrap()
}

#[test]
fn exports_every_readout_of_every_method_as_the_viewer_draws_it() {
    let dir = tempfile::tempdir().unwrap();
    let fused = dir.path().join("fused");
    let o = polfuse(&["fuse", "--method", "cf,frames,arbiter", "-o"], &fused);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = polfuse(&["export", "--bare"], &fused);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("120 images (arbiter, cf, frames)"), "{text}");
    for m in ["arbiter", "cf", "frames"] {
        let n = std::fs::read_dir(fused.join("png").join(m)).unwrap().count();
        assert_eq!(n, 40, "{m}");
    }
    // Readout 7 of the filter: each panel's pixels from the stacks.
    let stack = |q: &str| read_stack(&fused.join("cf").join(format!("{q}.npy"))).unwrap();
    let (i, a, d) = (stack("intensity"), stack("aolp"), stack("dolp"));
    let (w, h, rgb) = read_png_rgb(&fused.join("png/cf/00007.png"));
    assert_eq!((w as usize, h as usize), (3 * i.w, i.h));
    let (hsv, hot) = (polfuse_io::display::hsv(), polfuse_io::display::hot());
    let (mut masked, mut shown) = (0, 0);
    for y in 0..i.h {
        for x in 0..i.w {
            let k = y * i.w + x;
            let px = |panel: usize| {
                let at = (y * 3 * i.w + panel * i.w + x) * 3;
                [rgb[at], rgb[at + 1], rgb[at + 2]]
            };
            let g = unit_to_u8(i.frame(7)[k] as f64);
            assert_eq!(px(0), [g, g, g], "intensity at {x},{y}");
            let dolp = unit_to_u8(d.frame(7)[k] as f64);
            assert_eq!(px(2), hot[dolp as usize], "DoLP at {x},{y}");
            if (dolp as f64) < 0.35 * 255.0 {
                assert_eq!(px(1), [0, 0, 0], "masked AoLP at {x},{y}");
                masked += 1;
            } else {
                assert_eq!(px(1), hsv[unit_to_u8(aolp_to_unit(a.frame(7)[k] as f64)) as usize]);
                shown += 1;
            }
        }
    }
    assert!(masked > 0 && shown > 0, "{masked} masked, {shown} shown");
    // The arbiter's images add its E2P weight as a fourth panel.
    let weight = read_stack(&fused.join("arbiter/weight.npy")).unwrap();
    let (w4, h4, rgb4) = read_png_rgb(&fused.join("png/arbiter/00007.png"));
    assert_eq!((w4 as usize, h4 as usize), (4 * i.w, i.h));
    let mut nonzero = 0;
    for (k, &v) in weight.frame(7).iter().enumerate() {
        let (y, x) = (k / i.w, k % i.w);
        let at = (y * 4 * i.w + 3 * i.w + x) * 3;
        assert_eq!(
            [rgb4[at], rgb4[at + 1], rgb4[at + 2]],
            hot[unit_to_u8(v as f64) as usize]
        );
        nonzero += (v > 0.0) as usize;
    }
    assert!(nonzero > 0, "the weight map is all zero");
    labelled_and_video(&fused, &rgb, i.w, i.h);
}

/// The labelled export of the same folder: each panel of the filter's readout 7 holds the bare
/// render's pixels as zoom x zoom blocks, every caption strip and the legend are drawn (pixels differ
/// from the background), and the GIF holds one frame per readout with every method a row.
fn labelled_and_video(fused: &Path, bare: &[u8], w: usize, h: usize) {
    use polfuse::cli::figure::{panel_origin, Style, INK};
    let out = fused.join("labelled");
    let o = polfuse(&["export", "-o", out.to_str().unwrap()], fused);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let style = Style {
        zoom: 2,
        gain: 1.0,
        mask: 0.35,
    };
    let (fw, fh, rgb) = read_png_rgb(&out.join("cf/00007.png"));
    let (fw, fh) = (fw as usize, fh as usize);
    let (right, top) = panel_origin(3, w, &style);
    assert!(
        fw > right && fh >= top + 2 * h,
        "{fw}x{fh}: three 2x panels, captions and a legend"
    );
    let px = |x: usize, y: usize| {
        let at = (y * fw + x) * 3;
        [rgb[at], rgb[at + 1], rgb[at + 2]]
    };
    for panel in 0..3 {
        let (x0, y0) = panel_origin(panel, w, &style);
        for y in 0..h {
            for x in 0..w {
                let at = (y * 3 * w + panel * w + x) * 3;
                let want = [bare[at], bare[at + 1], bare[at + 2]];
                for (dx, dy) in [(0, 0), (1, 1)] {
                    assert_eq!(px(x0 + 2 * x + dx, y0 + 2 * y + dy), want, "panel {panel} at {x},{y}");
                }
            }
        }
        let ink = (0..y0).flat_map(|y| (x0..x0 + 2 * w).map(move |x| (x, y)));
        assert!(
            ink.filter(|&(x, y)| px(x, y) == INK).count() > 50,
            "panel {panel}: no caption"
        );
    }
    let legend = (0..fh).flat_map(|y| (right..fw).map(move |x| (x, y)));
    assert!(legend.filter(|&(x, y)| px(x, y) == INK).count() > 200, "no legend text");

    let gif_path = fused.join("side_by_side.gif");
    let o = polfuse(&["export", "--video", gif_path.to_str().unwrap()], fused);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let mut opts = gif::DecodeOptions::new();
    opts.set_color_output(gif::ColorOutput::RGBA);
    let mut d = opts.read_info(std::fs::File::open(&gif_path).unwrap()).unwrap();
    let (gw, gh) = (d.width() as usize, d.height() as usize);
    // Rows: arbiter (four panels, the widest), cf, frames; the legend beside them.
    assert!(gw > fw && gh >= 3 * (top + 2 * h), "{gw}x{gh}");
    let mut frames = Vec::new();
    while let Some(f) = d.read_next_frame().unwrap() {
        assert_eq!((f.width as usize, f.height as usize), (gw, gh));
        frames.push(f.buffer.to_vec());
    }
    assert_eq!(frames.len(), 40, "one frame per readout");
    assert!(frames[0] != frames[39], "the video does not change over time");
    let distinct: std::collections::HashSet<&[u8]> = frames[7].chunks(4).collect();
    assert!(distinct.len() > 50, "frame 7 has {} colours", distinct.len());
    // MP4 goes through ffmpeg: without it, one clear line and no file.
    let mp4 = fused.join("side_by_side.mp4");
    let o = polfuse(&["export", "--video", mp4.to_str().unwrap()], fused);
    let ffmpeg = Command::new("ffmpeg").arg("-version").output().is_ok();
    if ffmpeg {
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        assert!(std::fs::metadata(&mp4).unwrap().len() > 1000);
    } else {
        let e = String::from_utf8_lossy(&o.stderr);
        assert!(
            !o.status.success() && e.contains("ffmpeg, which is not installed"),
            "{e}"
        );
        assert!(!mp4.exists());
    }
}

#[test]
fn a_reconstruct_folder_exports_its_windows_and_bad_folders_are_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let rec = dir.path().join("rec");
    std::fs::create_dir(&rec).unwrap();
    for (q, frames) in [("intensity", 3), ("aolp", 3), ("dolp", 3)] {
        let mut w = NpyWriter::create(&rec.join(format!("{q}.npy")), 4, 5).unwrap();
        for k in 0..frames {
            w.push(&[0.1 * k as f32; 20]).unwrap();
        }
        w.finish().unwrap();
    }
    let out = dir.path().join("pngs");
    let o = polfuse(&["export", "--bare", "-o", out.to_str().unwrap()], &rec);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for k in 0..3 {
        let (w, h, _) = read_png_rgb(&out.join(format!("{k:05}.png")));
        assert_eq!((w, h), (15, 4));
    }
    // Labelled, a folder without settings.json names its panels "events".
    let o = polfuse(
        &["export", "--zoom", "1", "-o", out.join("labelled").to_str().unwrap()],
        &rec,
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (w, h, _) = read_png_rgb(&out.join("labelled/00002.png"));
    assert!(w > 15 && h > 4, "{w}x{h}");
    // A video of a format polfuse does not write.
    let o = polfuse(&["export", "--video", "x.avi"], &rec);
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && e.contains("must end in .gif or .mp4"), "{e}");
    // Stacks of different lengths.
    let mut w = NpyWriter::create(&rec.join("aolp.npy"), 4, 5).unwrap();
    w.push(&[0.0; 20]).unwrap();
    w.finish().unwrap();
    let o = polfuse(&["export"], &rec);
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && e.contains("aolp.npy holds (1, 4, 5)"), "{e}");
    // No stacks at all.
    let o = polfuse(&["export"], dir.path().join("pngs").as_path());
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && e.contains("no intensity.npy"), "{e}");
}
