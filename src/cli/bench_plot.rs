//! `polfuse bench --plot FILE.svg|FILE.png`: run time against error as a picture, one panel per error (intensity
//! |Δ ln|, DoLP-weighted AoLP error, DoLP MAE) with compute per second of recording on a log axis, one
//! small point per method and scene and one large labelled point per method (the mean error over the
//! scenes at the geometric mean compute), and the table of those means beneath.

use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

/// One method on one scene, as the bench measured it.
pub struct Point<'a> {
    pub scene: &'a str,
    pub method: &'a str,
    /// Intensity |Δ ln|, AoLP (w) in degrees, DoLP MAE.
    pub errors: [f64; 3],
    pub compute_ms_per_s: f64,
}

const PANELS: [&str; 3] = ["intensity |Δ ln|", "AoLP (w), degrees", "DoLP MAE"];
const COLOURS: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];

/// Per method in order of first appearance: (name, mean errors, geometric-mean compute).
fn means<'a>(points: &[Point<'a>]) -> Vec<(&'a str, [f64; 3], f64)> {
    let mut methods: Vec<&str> = Vec::new();
    for p in points {
        if !methods.contains(&p.method) {
            methods.push(p.method);
        }
    }
    methods
        .into_iter()
        .map(|m| {
            let of: Vec<&Point> = points.iter().filter(|p| p.method == m).collect();
            let n = of.len() as f64;
            let e = std::array::from_fn(|q| of.iter().map(|p| p.errors[q]).sum::<f64>() / n);
            let c = (of.iter().map(|p| p.compute_ms_per_s.max(1e-3).ln()).sum::<f64>() / n).exp();
            (m, e, c)
        })
        .collect()
}

/// The picture's format, from the name: SVG or PNG.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Kind {
    Svg,
    Png,
}

fn kind(path: &Path) -> anyhow::Result<Kind> {
    match path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase)
        .as_deref()
    {
        Some("svg") => Ok(Kind::Svg),
        Some("png") => Ok(Kind::Png),
        _ => anyhow::bail!(
            "{}: --plot writes SVG or PNG (give a .svg or .png name)",
            path.display()
        ),
    }
}

/// Refuses a name that is neither `.svg` nor `.png`.
pub fn check_path(path: &Path) -> anyhow::Result<()> {
    kind(path).map(|_| ())
}

/// Writes the picture to `path` (SVG or PNG by its name; `title` above it).
pub fn write(path: &Path, title: &str, points: &[Point]) -> anyhow::Result<()> {
    let kind = kind(path)?;
    anyhow::ensure!(!points.is_empty(), "nothing to plot");
    // 560 px tall for up to four methods; a table row more per method beyond.
    let (w, h) = (1200u32, 560 + 22 * (means(points).len().saturating_sub(4)) as u32);
    let bytes = match kind {
        Kind::Svg => {
            let mut svg = String::new();
            draw(
                SVGBackend::with_string(&mut svg, (w, h)).into_drawing_area(),
                title,
                points,
            )?;
            svg.into_bytes()
        }
        Kind::Png => {
            let mut rgb = vec![0u8; (w * h * 3) as usize];
            let backend = super::bitmap_text::BitmapText(BitMapBackend::with_buffer(&mut rgb, (w, h)));
            draw(backend.into_drawing_area(), title, points)?;
            super::figure::Canvas {
                width: w as usize,
                height: h as usize,
                rgb,
            }
            .png()?
        }
    };
    // The I/O error names the file already.
    Ok(polfuse_io::output::atomic::write_atomic(path, &bytes)?)
}

/// Draws the panels and the table on `root`.
fn draw<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, title: &str, points: &[Point]) -> anyhow::Result<()>
where
    DB::ErrorType: 'static,
{
    let means = means(points);
    {
        root.fill(&WHITE)?;
        let root = root.titled(title, ("sans-serif", 18))?;
        let (plots, table) = root.split_vertically(380);
        let (lo, hi) = points.iter().fold((f64::MAX, 0f64), |(a, b), p| {
            let c = p.compute_ms_per_s.max(1e-3);
            (a.min(c), b.max(c))
        });
        let x = (lo / 2.0)..(hi * 2.0);
        for (q, area) in plots.split_evenly((1, 3)).iter().enumerate() {
            let top = points.iter().map(|p| p.errors[q]).fold(0f64, f64::max).max(1e-6) * 1.1;
            let mut chart = ChartBuilder::on(area)
                .caption(PANELS[q], ("sans-serif", 15))
                .margin(12)
                .x_label_area_size(36)
                .y_label_area_size(52)
                .build_cartesian_2d(x.clone().log_scale(), 0f64..top)?;
            chart
                .configure_mesh()
                .x_desc("compute, ms per second of recording")
                .y_desc("error (lower is better)")
                .x_labels(6)
                .y_labels(6)
                .draw()?;
            for (k, (m, e, c)) in means.iter().enumerate() {
                let colour = COLOURS[k % COLOURS.len()];
                let scenes = points.iter().filter(|p| p.method == *m);
                chart
                    .draw_series(scenes.map(|p| {
                        Circle::new((p.compute_ms_per_s.max(1e-3), p.errors[q]), 2, colour.mix(0.5).filled())
                    }))?;
                chart.draw_series([Circle::new((*c, e[q]), 6, colour.filled())])?;
                chart.draw_series([Text::new(m.to_string(), (*c, e[q]), ("sans-serif", 13).into_font())])?;
            }
        }
        // The table of the means beneath the panels, a column at a time (SVG collapses runs of spaces).
        let font = ("sans-serif", 14).into_font();
        let columns = [40, 260, 540, 760, 960];
        let header = [
            "method",
            "intensity |Δ ln|",
            "AoLP (w) deg",
            "DoLP MAE",
            "compute ms / s",
        ];
        for (x, text) in columns.iter().zip(header) {
            table.draw(&Text::new(text.to_string(), (*x, 20), font.clone()))?;
        }
        for (k, (m, e, c)) in means.iter().enumerate() {
            let colour = COLOURS[k % COLOURS.len()];
            let cells = [
                m.to_string(),
                format!("{:.4}", e[0]),
                format!("{:.2}", e[1]),
                format!("{:.4}", e[2]),
                format!("{c:.1}"),
            ];
            for (x, text) in columns.iter().zip(cells) {
                table.draw(&Text::new(text, (*x, 44 + 22 * k as i32), font.clone().color(&colour)))?;
            }
        }
        let scenes: Vec<&str> = points.iter().fold(Vec::new(), |mut v, p| {
            if !v.contains(&p.scene) {
                v.push(p.scene);
            }
            v
        });
        let note = format!(
            "means over {} scenes ({}); small points: each scene; compute: geometric mean",
            scenes.len(),
            scenes.join(", ")
        );
        table.draw(&Text::new(
            note,
            (40, 54 + 22 * means.len() as i32),
            ("sans-serif", 13).into_font(),
        ))?;
        root.present()?;
    }
    Ok(())
}
