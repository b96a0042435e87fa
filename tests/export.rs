//! `polfuse export` end to end: the PNGs of a `fuse` folder (one set per method) and of a
//! `reconstruct`-style folder, their size and pixels against the stacks, and clear errors for folders
//! without stacks and for stacks of different shapes.

use polfuse_io::format::npy::{read_stack, NpyWriter};
use polfuse_io::polarization::{aolp_to_unit, unit_to_u8};
use std::path::Path;
use std::process::Command;

fn polfuse(args: &[&str], dir: &Path) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_polfuse"))
        .args(args)
        .arg(dir)
        .output()
        .unwrap()
}

fn decode(p: &Path) -> (u32, u32, Vec<u8>) {
    let d = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(p).unwrap()));
    let mut r = d.read_info().unwrap();
    let mut buf = vec![0; r.output_buffer_size().unwrap()];
    let info = r.next_frame(&mut buf).unwrap();
    assert_eq!(info.color_type, png::ColorType::Rgb);
    buf.truncate(info.buffer_size());
    (info.width, info.height, buf)
}

#[test]
fn exports_every_readout_of_every_method_as_the_viewer_draws_it() {
    let dir = tempfile::tempdir().unwrap();
    let fused = dir.path().join("fused");
    let o = polfuse(&["fuse", "--method", "cf,frames,arbiter", "-o"], &fused);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = polfuse(&["export"], &fused);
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
    let (w, h, rgb) = decode(&fused.join("png/cf/00007.png"));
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
    let (w4, h4, rgb4) = decode(&fused.join("png/arbiter/00007.png"));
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
    let o = Command::new(env!("CARGO_BIN_EXE_polfuse"))
        .arg("export")
        .arg(&rec)
        .arg("-o")
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for k in 0..3 {
        let (w, h, _) = decode(&out.join(format!("{k:05}.png")));
        assert_eq!((w, h), (15, 4));
    }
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
