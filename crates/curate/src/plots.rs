//! PNG figures of a curation run: `coverage.png`, each descriptor's spread over the
//! clips that reached selection against the clips it retained (the coverage ratio's
//! ingredients), and `scores.png`, histograms of the figures each stage decided on,
//! split into clips the stage passed and clips it rejected.

use crate::config::CurateConfig;
use crate::descriptors::GROUPS;
use crate::error::CurateError;
use crate::pipeline::{ClipResult, SELECTION};
use crate::select::coverage;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};

type Area<'a> = DrawingArea<BitMapBackend<'a>, Shift>;

const GROUP_COLORS: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(23, 190, 207),
];
const PASSED: RGBColor = RGBColor(70, 130, 200);
const REJECTED: RGBColor = RGBColor(210, 70, 50);

/// A plotters failure, kept as its text: plotters' error types are generic over the
/// drawing backend.
#[derive(Debug, thiserror::Error)]
#[error("drawing: {0}")]
pub struct DrawError(String);

fn draw_err<E: std::fmt::Debug>(e: E) -> DrawError {
    DrawError(format!("{e:?}"))
}

/// Renders into a temporary file next to `path`, then renames it into place, so a
/// failed drawing leaves no partial PNG.
fn render(path: &Path, size: (u32, u32), draw: impl FnOnce(&Area) -> Result<(), DrawError>) -> Result<PathBuf, CurateError> {
    let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("plot.png");
    let tmp = path.with_file_name(format!(".{}.tmp.png", name.trim_end_matches(".png")));
    let drawn = (|| {
        let root = BitMapBackend::new(&tmp, size).into_drawing_area();
        root.fill(&WHITE).map_err(draw_err)?;
        draw(&root)?;
        root.present().map_err(draw_err)
    })();
    if let Err(e) = drawn {
        let _ = std::fs::remove_file(&tmp);
        return Err(CurateError::Plot { file: path.to_path_buf(), source: e });
    }
    std::fs::rename(&tmp, path).map_err(|source| CurateError::Write { file: path.to_path_buf(), source })?;
    Ok(path.to_path_buf())
}

/// Writes `dir/coverage.png` and `dir/scores.png`; returns their paths.
pub fn write_plots(results: &[ClipResult], cfg: &CurateConfig, dir: &Path) -> Result<Vec<PathBuf>, CurateError> {
    std::fs::create_dir_all(dir).map_err(|source| CurateError::CreateDir { dir: dir.to_path_buf(), source })?;
    Ok(vec![coverage_plot(results, &dir.join("coverage.png"))?, scores_plot(results, cfg, &dir.join("scores.png"))?])
}

fn coverage_plot(results: &[ClipResult], path: &Path) -> Result<PathBuf, CurateError> {
    let cands: Vec<&ClipResult> = results.iter().filter(|r| r.output.is_some() && !r.descriptors.is_empty()).collect();
    let input: Vec<Vec<f64>> = cands.iter().map(|r| r.descriptors.iter().map(|d| d.value).collect()).collect();
    let kept: Vec<&[f64]> = cands.iter().zip(&input).filter(|(r, _)| r.passed(SELECTION)).map(|(_, v)| v.as_slice()).collect();
    let rows: Vec<&[f64]> = input.iter().map(Vec::as_slice).collect();
    let cov = coverage(&rows, &kept);
    let groups: Vec<usize> = cands
        .first()
        .map_or(Vec::new(), |r| r.descriptors.iter().map(|d| GROUPS.iter().position(|g| *g == d.group).unwrap_or(0)).collect());
    let mut ratios: Vec<f64> = cov.iter().filter_map(|c| c.ratio()).collect();
    ratios.sort_by(f64::total_cmp);
    let median = ratios.get(ratios.len() / 2).copied();
    let d = cov.len().max(1) as f64;
    let title = format!(
        "descriptor coverage: {} clips reached selection, {} retained; median range ratio {}",
        cands.len(),
        kept.len(),
        median.map_or("n/a".into(), |m| format!("{m:.3}"))
    );
    render(path, (1400, 900), |root| {
        let root = root.titled(&title, ("sans-serif", 22)).map_err(draw_err)?;
        let (top, bottom) = root.split_vertically(400);
        let y_max = ratios.last().copied().unwrap_or(1.0).max(1.0) * 1.08;
        let mut chart = ChartBuilder::on(&top)
            .caption("retained / input 5-95 % range per non-constant descriptor (line: median)", ("sans-serif", 16))
            .margin(10)
            .x_label_area_size(30)
            .y_label_area_size(50)
            .build_cartesian_2d(-0.5f64..d - 0.5, 0.0f64..y_max)
            .map_err(draw_err)?;
        chart
            .configure_mesh()
            .disable_x_mesh()
            .x_desc("descriptor")
            .x_label_formatter(&|v| format!("{v:.0}"))
            .y_desc("range ratio")
            .draw()
            .map_err(draw_err)?;
        for (g, name) in GROUPS.iter().enumerate() {
            let color = GROUP_COLORS[g];
            let bars =
                cov.iter().enumerate().filter(|(k, _)| groups.get(*k) == Some(&g)).filter_map(|(k, c)| c.ratio().map(|r| (k as f64, r)));
            chart
                .draw_series(bars.map(|(x, r)| Rectangle::new([(x - 0.4, 0.0), (x + 0.4, r)], color.filled())))
                .map_err(draw_err)?
                .label(*name)
                .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 12, y + 5)], color.filled()));
        }
        if let Some(m) = median {
            chart.draw_series(LineSeries::new([(-0.5, m), (d - 0.5, m)], BLACK.stroke_width(2))).map_err(draw_err)?;
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::LowerRight)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()
            .map_err(draw_err)?;

        let mut chart = ChartBuilder::on(&bottom)
            .caption(
                "values scaled to the input's min..max: grey = input 5-95 %, colour = retained 5-95 %, thin = input min..max",
                ("sans-serif", 16),
            )
            .margin(10)
            .x_label_area_size(30)
            .y_label_area_size(50)
            .build_cartesian_2d(-0.5f64..d - 0.5, -0.02f64..1.02)
            .map_err(draw_err)?;
        chart
            .configure_mesh()
            .disable_x_mesh()
            .x_desc("descriptor")
            .x_label_formatter(&|v| format!("{v:.0}"))
            .y_desc("scaled value")
            .draw()
            .map_err(draw_err)?;
        for (k, c) in cov.iter().enumerate() {
            let [lo, hi] = c.input_min_max;
            let span = hi - lo;
            if span.is_nan() || span <= 1e-12 {
                continue;
            }
            let s = |v: f64| (v - lo) / (hi - lo);
            let x = k as f64;
            let color = GROUP_COLORS[groups.get(k).copied().unwrap_or(0)];
            chart.draw_series(LineSeries::new([(x, 0.0), (x, 1.0)], RGBColor(190, 190, 190).stroke_width(1))).map_err(draw_err)?;
            chart
                .draw_series([Rectangle::new([(x - 0.4, s(c.input[0])), (x + 0.4, s(c.input[1]))], RGBColor(200, 200, 200).filled())])
                .map_err(draw_err)?;
            if !kept.is_empty() {
                chart
                    .draw_series([Rectangle::new([(x - 0.2, s(c.retained[0])), (x + 0.2, s(c.retained[1]))], color.filled())])
                    .map_err(draw_err)?;
            }
        }
        Ok(())
    })
}

/// One histogram panel: per clip the figure and whether this stage rejected it.
struct Histogram {
    title: String,
    x_label: &'static str,
    values: Vec<(f64, bool)>,
    limit: Option<f64>,
}

/// The figure `figure` (times `scale`) of every clip's `stage` decision.
fn stage_figure(results: &[ClipResult], stage: &str, figure: &str, scale: f64) -> Vec<(f64, bool)> {
    results
        .iter()
        .flat_map(|r| &r.decisions)
        .filter(|d| d.stage == stage)
        .filter_map(|d| d.figures.get(figure).filter(|v| v.is_finite()).map(|v| (v * scale, d.rejected())))
        .collect()
}

fn scores_plot(results: &[ClipResult], cfg: &CurateConfig, path: &Path) -> Result<PathBuf, CurateError> {
    let step_ratio: Vec<(f64, bool)> = results
        .iter()
        .flat_map(|r| &r.decisions)
        .filter(|d| d.stage == crate::repair::STAGE)
        .filter_map(|d| Some((d.figures.get("max_step_rad")? / d.figures.get("threshold_rad")?.max(1e-12), d.rejected())))
        .collect();
    let panels = [
        Histogram {
            title: "quality: clip score".into(),
            x_label: "weighted RMS of metric / limit",
            values: stage_figure(results, crate::quality::STAGE, "score", 1.0),
            limit: Some(cfg.quality.max_score),
        },
        Histogram {
            title: "repair: largest joint change per frame".into(),
            x_label: "max step / event threshold",
            values: step_ratio,
            limit: Some(1.0),
        },
        Histogram {
            title: "geometric: frames beyond a target-error limit".into(),
            x_label: "bad-frame fraction",
            values: stage_figure(results, crate::geometric::STAGE, "bad_frame_fraction", 1.0),
            limit: Some(cfg.geometric.max_bad_fraction),
        },
        Histogram {
            title: "align: sole penetration after the height shift".into(),
            x_label: "penetration (mm)",
            values: stage_figure(results, crate::align::STAGE, "penetration_after_m", 1e3),
            limit: Some(cfg.align.max_penetration_m * 1e3),
        },
        Histogram {
            title: "quality: 99th percentile joint speed".into(),
            x_label: "rad/s",
            values: stage_figure(results, crate::quality::STAGE, "joint_speed_p99_rps", 1.0),
            limit: Some(cfg.quality.joint_velocity_rps),
        },
        Histogram {
            title: "quality: 90th percentile contact-foot speed".into(),
            x_label: "m/s",
            values: stage_figure(results, crate::quality::STAGE, "foot_slide_p90_mps", 1.0),
            limit: Some(cfg.quality.slide_mps),
        },
    ];
    let title = format!("per-clip stage figures over {} clips (blue: passed the stage, red: rejected by it; line: limit)", results.len());
    render(path, (1500, 900), |root| {
        let root = root.titled(&title, ("sans-serif", 22)).map_err(draw_err)?;
        for (area, h) in root.split_evenly((2, 3)).iter().zip(&panels) {
            histogram(area, h)?;
        }
        Ok(())
    })
}

fn histogram(area: &Area, h: &Histogram) -> Result<(), DrawError> {
    let (mut lo, mut hi) = h.values.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| (lo.min(v.0), hi.max(v.0)));
    if let Some(l) = h.limit {
        (lo, hi) = (lo.min(l), hi.max(l));
    }
    if !lo.is_finite() {
        (lo, hi) = (0.0, 1.0);
    }
    lo = lo.min(0.0);
    if hi - lo < 1e-9 {
        hi = lo + 1.0;
    }
    let bins = ((h.values.len() as f64).sqrt().ceil() as usize * 2).clamp(8, 40);
    let width = (hi - lo) / bins as f64;
    let mut counts = vec![[0usize; 2]; bins];
    for &(v, rejected) in &h.values {
        let b = (((v - lo) / width) as usize).min(bins - 1);
        counts[b][rejected as usize] += 1;
    }
    let top = counts.iter().map(|c| c[0] + c[1]).max().unwrap_or(0).max(1) as f64 * 1.1;
    let caption = format!("{} ({} clips)", h.title, h.values.len());
    let mut chart = ChartBuilder::on(area)
        .caption(caption, ("sans-serif", 16))
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(40)
        .build_cartesian_2d(lo..hi + width * 0.5, 0.0f64..top)
        .map_err(draw_err)?;
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_desc(h.x_label)
        .y_desc("clips")
        .y_labels((top as usize + 1).min(10))
        .y_label_formatter(&|v| format!("{v:.0}"))
        .draw()
        .map_err(draw_err)?;
    let bar = |b: usize, y0: f64, y1: f64, color: RGBColor| {
        let x = lo + b as f64 * width;
        Rectangle::new([(x + width * 0.05, y0), (x + width * 0.95, y1)], color.filled())
    };
    chart
        .draw_series(counts.iter().enumerate().filter(|(_, c)| c[0] > 0).map(|(b, c)| bar(b, 0.0, c[0] as f64, PASSED)))
        .map_err(draw_err)?;
    chart
        .draw_series(counts.iter().enumerate().filter(|(_, c)| c[1] > 0).map(|(b, c)| bar(b, c[0] as f64, (c[0] + c[1]) as f64, REJECTED)))
        .map_err(draw_err)?;
    if let Some(l) = h.limit {
        chart.draw_series(LineSeries::new([(l, 0.0), (l, top)], BLACK.stroke_width(2))).map_err(draw_err)?;
    }
    Ok(())
}
