//! A PNG of a clip's action gate over time: m^M and m^L (solid) and the raw smoothstep
//! scores g^M, g^L before smoothing (thin), so a person can see when and how fast the
//! gate hands authority between upper body and legs. Rendered in memory and written
//! atomically (bodyhand_fileio): a failed run leaves no partial picture.

use crate::action_gate::GateOutput;
use plotters::prelude::*;
use std::path::Path;

const SIZE: (u32, u32) = (1200, 520);

/// A drawn curve: legend label, the value it plots, colour, line width (px).
type Curve = (&'static str, fn(&GateOutput) -> f64, RGBColor, u32);

/// Why the gate plot was not written.
#[derive(Debug, thiserror::Error)]
pub enum GatePlotError {
    /// plotters' error, kept as its text (its types are generic over the backend).
    #[error("{}: drawing the gate plot: {message}", path.display())]
    Draw { path: std::path::PathBuf, message: String },
    #[error("{}: encoding the gate plot", path.display())]
    Encode { path: std::path::PathBuf, source: png::EncodingError },
    #[error("{}: cannot write the gate plot", path.display())]
    Write { path: std::path::PathBuf, source: std::io::Error },
}

/// Draws `gate` (one output per frame at `fps`) and writes it to `path` as PNG.
pub fn plot_gate_timeline(path: &Path, title: &str, gate: &[GateOutput], fps: f64) -> Result<(), GatePlotError> {
    let draw_err = |e: &dyn std::fmt::Debug| GatePlotError::Draw { path: path.to_path_buf(), message: format!("{e:?}") };
    let (w, h) = SIZE;
    let mut rgb = vec![0u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, SIZE).into_drawing_area();
        root.fill(&WHITE).map_err(|e| draw_err(&e))?;
        let t_end = (gate.len().max(2) - 1) as f64 / fps;
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 22))
            .margin(14)
            .x_label_area_size(40)
            .y_label_area_size(50)
            .build_cartesian_2d(0.0..t_end, 0.0..1.05)
            .map_err(|e| draw_err(&e))?;
        chart.configure_mesh().x_desc("time (s)").y_desc("gate").draw().map_err(|e| draw_err(&e))?;
        let t = |k: usize| k as f64 / fps;
        let series: [Curve; 4] = [
            ("g^M raw", |o| o.g_manip, RGBColor(240, 170, 160), 1),
            ("g^L raw", |o| o.g_loco, RGBColor(160, 190, 240), 1),
            ("m^M (upper body, hands)", |o| o.m_manip, RGBColor(200, 40, 30), 3),
            ("m^L (legs)", |o| o.m_loco, RGBColor(30, 80, 200), 3),
        ];
        for (label, value, color, width) in series {
            chart
                .draw_series(LineSeries::new(gate.iter().enumerate().map(|(k, o)| (t(k), value(o))), color.stroke_width(width)))
                .map_err(|e| draw_err(&e))?
                .label(label)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(width)));
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::LowerRight)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()
            .map_err(|e| draw_err(&e))?;
        root.present().map_err(|e| draw_err(&e))?;
    }
    let mut bytes = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut bytes, w, h);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut writer = enc.write_header().map_err(|source| GatePlotError::Encode { path: path.to_path_buf(), source })?;
        writer.write_image_data(&rgb).map_err(|source| GatePlotError::Encode { path: path.to_path_buf(), source })?;
    }
    bodyhand_fileio::write_atomic(path, &bytes).map_err(|source| GatePlotError::Write { path: path.to_path_buf(), source })
}
