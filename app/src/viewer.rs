//! The window: a control bar (source, progress, time slider, follow-live, intensity gain, AoLP mask) over
//! a grid with one row per method (frames, complementary filter, E2P, arbiter) and one column per
//! quantity (intensity, AoLP, DoLP), plus the arbiter's weights beside its row: every candidate's in
//! one colour (red the frames, green the filter, blue E2P) with their means, or E2P's alone where only
//! it was written. Textures are redrawn only when the readout or a setting changes.

use crate::live::Message;
use crate::render::{mean_weights, render, render_candidate_weights, render_weights, Settings, CANDIDATES, QUANTITIES};
use crate::timeline::Timeline;
use eframe::egui;
use std::sync::mpsc::Receiver;

pub struct Viewer {
    title: String,
    timeline: Timeline,
    live: Option<Receiver<Message>>,
    status: String,
    /// Run index shown, and whether to jump to each new readout.
    shown: usize,
    follow: bool,
    settings: Settings,
    /// Textures per (method row, quantity), the arbiter's weight map, and what they show.
    textures: Vec<[Option<egui::TextureHandle>; 3]>,
    weights: Option<egui::TextureHandle>,
    drawn: Option<(usize, Settings)>,
}

impl Viewer {
    pub fn new(title: String, timeline: Timeline, live: Option<Receiver<Message>>) -> Self {
        let status = match (&live, timeline.range()) {
            (Some(_), _) => "fusing…".to_string(),
            (None, Some((a, b))) => format!("{} readouts", b - a + 1),
            (None, None) => "empty".to_string(),
        };
        // Live runs follow the newest readout; a folder opens at its first.
        let follow = live.is_some();
        Self {
            title,
            timeline,
            live,
            status,
            shown: 0,
            follow,
            settings: Settings::default(),
            textures: Vec::new(),
            weights: None,
            drawn: None,
        }
    }

    fn receive(&mut self) {
        let Some(rx) = &self.live else { return };
        while let Ok(m) = rx.try_recv() {
            match m {
                Message::Readout(r) => {
                    self.status = format!("fusing… {:.2} s", r.t_us as f64 * 1e-6);
                    self.timeline.push(*r);
                }
                Message::Done(n) => {
                    self.status = if n == 0 {
                        "done: no readout (the frame-based methods need APS frames)".into()
                    } else {
                        format!("done: {n} readouts")
                    };
                }
                Message::Failed(e) => self.status = format!("failed: {e}"),
            }
        }
        if let (true, Some((_, last))) = (self.follow, self.timeline.range()) {
            self.shown = last;
        }
    }

    fn redraw(&mut self, ctx: &egui::Context) {
        let Some(r) = self.timeline.get(self.shown) else { return };
        if self.drawn == Some((self.shown, self.settings)) {
            return;
        }
        self.textures.resize_with(r.images.len(), Default::default);
        for (row, (m, img)) in r.images.iter().enumerate() {
            for (q, rgb) in render(img, &self.settings).into_iter().enumerate() {
                let image = egui::ColorImage::from_rgb([img.width, img.height], &rgb);
                let options = egui::TextureOptions::NEAREST;
                match &mut self.textures[row][q] {
                    Some(t) => t.set(image, options),
                    slot => *slot = Some(ctx.load_texture(format!("{m}-{}", QUANTITIES[q]), image, options)),
                }
            }
        }
        let rgb = match (&r.candidate_weights, &r.arbiter_weights, r.images.first()) {
            (Some(w), _, Some((_, img))) => Some((img, render_candidate_weights(w, img.width * img.height))),
            (None, Some(w), Some((_, img))) => Some((img, render_weights(w))),
            _ => None,
        };
        if let Some((img, rgb)) = rgb {
            let image = egui::ColorImage::from_rgb([img.width, img.height], &rgb);
            let options = egui::TextureOptions::NEAREST;
            match &mut self.weights {
                Some(t) => t.set(image, options),
                slot => *slot = Some(ctx.load_texture("arbiter-weight", image, options)),
            }
        }
        self.drawn = Some((self.shown, self.settings));
    }
}

impl eframe::App for Viewer {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        self.receive();
        let ctx = ui.ctx().clone();
        egui::Panel::top("controls").show(ui, |ui| {
            ui.horizontal(|ui| {
                ui.strong(&self.title);
                ui.label(&self.status);
            });
            ui.horizontal(|ui| {
                if let Some((first, last)) = self.timeline.range() {
                    let slider = egui::Slider::new(&mut self.shown, first..=last).text("readout");
                    if ui.add(slider).changed() {
                        self.follow = self.shown == last;
                    }
                    ui.checkbox(&mut self.follow, "follow");
                    if let Some(r) = self.timeline.get(self.shown) {
                        ui.label(format!("t = {:.3} s, {} events", r.t_us as f64 * 1e-6, r.events));
                    }
                }
                ui.separator();
                ui.add(
                    egui::Slider::new(&mut self.settings.gain, 0.25..=8.0)
                        .logarithmic(true)
                        .text("gain"),
                );
                ui.add(egui::Slider::new(&mut self.settings.mask, 0.0..=1.0).text("AoLP mask (DoLP)"));
            });
        });
        self.redraw(&ctx);
        egui::CentralPanel::default().show(ui, |ui| {
            let Some(r) = self.timeline.get(self.shown) else {
                ui.label("waiting for the first readout…");
                return;
            };
            let names: Vec<String> = r.images.iter().map(|(m, _)| m.to_string()).collect();
            let (w, h) = r.images.first().map_or((1, 1), |(_, i)| (i.width, i.height));
            let label_w = 70.0;
            let has_weights = r.arbiter_weights.is_some() || r.candidate_weights.is_some();
            let columns = if has_weights { 4.0 } else { 3.0 };
            let cell_w = ((ui.available_width() - label_w) / columns - 8.0).max(32.0);
            let rows = names.len().max(1) as f32;
            let cell_h = ((ui.available_height() - 24.0) / rows - 8.0).max(24.0);
            let scale = (cell_w / w as f32).min(cell_h / h as f32);
            let size = egui::vec2(w as f32 * scale, h as f32 * scale);
            egui::Grid::new("estimates").spacing([6.0, 6.0]).show(ui, |ui| {
                ui.label("");
                for q in QUANTITIES {
                    ui.strong(q);
                }
                match (&r.candidate_weights, has_weights) {
                    (Some(cw), _) => {
                        let means = mean_weights(cw, w * h);
                        let text: Vec<String> = CANDIDATES
                            .iter()
                            .zip(&means)
                            .map(|(c, m)| format!("{c} {m:.2}"))
                            .collect();
                        ui.vertical(|ui| {
                            ui.strong("weights: R frames, G cf, B e2p");
                            ui.small(format!("mean {}", text.join(" · ")));
                        });
                    }
                    (None, true) => {
                        ui.strong("E2P weight");
                    }
                    _ => {}
                }
                ui.end_row();
                for (row, name) in names.iter().enumerate() {
                    ui.strong(name);
                    for tex in self.textures.get(row).into_iter().flatten().flatten() {
                        ui.add(
                            egui::Image::from_texture(egui::load::SizedTexture::from_handle(tex))
                                .fit_to_exact_size(size),
                        );
                    }
                    if let (true, Some(tex)) = (name == "arbiter", &self.weights) {
                        ui.add(
                            egui::Image::from_texture(egui::load::SizedTexture::from_handle(tex))
                                .fit_to_exact_size(size),
                        );
                    }
                    ui.end_row();
                }
            });
        });
    }
}
