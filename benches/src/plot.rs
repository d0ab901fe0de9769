//! PNG figures of the harnesses (plotters, with an embedded DejaVu font: the machine needs no
//! fonts installed).

use std::path::Path;

use anyhow::Result;
use plotters::prelude::*;
use plotters::style::register_font;

fn register() {
    // Registering twice is harmless; a failure only means plotters falls back to no text.
    let _ = register_font("sans-serif", FontStyle::Normal, dejavu::sans::regular());
}

/// One histogram panel per stage (ms, log-spaced) and the timeline of chunk acceptances against the deadline
/// the servo asked for (slack = needed_by - accepted; below zero the chunk was late).
pub fn e2e(path: &Path, stages: &[(&str, &Vec<u64>)], timeline: &[(u64, u64)]) -> Result<()> {
    register();
    let root = BitMapBackend::new(path, (1400, 1000)).into_drawing_area();
    root.fill(&WHITE)?;
    let (top, bottom) = root.split_vertically(620);
    let panels = top.split_evenly((2, 3));
    for (area, (name, values)) in panels.iter().zip(stages) {
        // Log-spaced bins: latencies span microseconds to the odd 100 ms stall.
        let ms: Vec<f64> = values.iter().map(|&v| (v as f64 / 1e6).max(1e-3)).collect();
        let lo = ms.iter().copied().fold(f64::INFINITY, f64::min).min(1.0) * 0.95;
        let hi = ms.iter().copied().fold(0.0f64, f64::max).max(lo * 10.0) * 1.05;
        let bins = 40usize;
        let step = (hi / lo).ln() / bins as f64;
        let edge = |i: usize| lo * (step * i as f64).exp();
        let mut counts = vec![0u32; bins];
        for v in &ms {
            counts[(((v / lo).ln() / step) as usize).min(bins - 1)] += 1;
        }
        let top_count = counts.iter().copied().max().unwrap_or(1).max(1);
        let mut chart = ChartBuilder::on(area)
            .caption(format!("{name} (n={})", ms.len()), ("sans-serif", 16))
            .margin(8)
            .x_label_area_size(30)
            .y_label_area_size(40)
            .build_cartesian_2d((lo..hi).log_scale(), 0u32..top_count + top_count / 10 + 1)?;
        chart
            .configure_mesh()
            .x_desc("ms (log)")
            .x_labels(6)
            .y_desc("count")
            .label_style(("sans-serif", 11))
            .draw()?;
        chart.draw_series(counts.iter().enumerate().map(|(i, &c)| {
            Rectangle::new([(edge(i), 0), (edge(i + 1), c)], BLUE.mix(0.6).filled())
        }))?;
    }
    let t0 = timeline.first().map_or(0, |t| t.0);
    let points: Vec<(f64, f64)> = timeline
        .iter()
        .map(|&(accepted, needed)| {
            (
                (accepted - t0) as f64 / 1e9,
                (needed as f64 - accepted as f64) / 1e6,
            )
        })
        .collect();
    let (lo, hi) = points
        .iter()
        .fold((0.0f64, 1.0f64), |(lo, hi), p| (lo.min(p.1), hi.max(p.1)));
    let t_max = points.last().map_or(1.0, |p| p.0.max(1.0));
    let mut chart = ChartBuilder::on(&bottom)
        .caption(
            "chunk acceptance slack: deadline (needed by) - accepted",
            ("sans-serif", 18),
        )
        .margin(12)
        .x_label_area_size(35)
        .y_label_area_size(55)
        .build_cartesian_2d(0.0..t_max, (lo * 1.1 - 1.0)..(hi * 1.1))?;
    chart
        .configure_mesh()
        .x_desc("time since first chunk, s")
        .y_desc("slack, ms")
        .label_style(("sans-serif", 12))
        .draw()?;
    chart.draw_series(LineSeries::new(
        [(0.0, 0.0), (t_max, 0.0)],
        RED.stroke_width(1),
    ))?;
    chart.draw_series(points.iter().map(|&(t, s)| {
        Circle::new(
            (t, s),
            3,
            if s < 0.0 {
                RED.filled()
            } else {
                GREEN.mix(0.8).filled()
            },
        )
    }))?;
    root.present()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_e2e_figure_is_drawn() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("e2e.png");
        let a: Vec<u64> = (1..500).map(|i| i * 10_000).collect();
        let b: Vec<u64> = (1..500).map(|i| 2_000_000 + (i % 17) * 50_000).collect();
        let stages = [
            ("a", &a),
            ("b", &b),
            ("c", &a),
            ("d", &b),
            ("e", &a),
            ("f", &b),
        ];
        let timeline: Vec<(u64, u64)> = (0..40u64)
            .map(|k| {
                (
                    k * 400_000_000,
                    k * 400_000_000 + 50_000_000 - (k % 5) * 30_000_000,
                )
            })
            .collect();
        super::e2e(&path, &stages, &timeline).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        assert_eq!(&bytes[1..4], b"PNG");
        assert!(
            bytes.len() > 20_000,
            "a figure with text and bars, not a blank page"
        );
        if let Ok(keep) = std::env::var("FLOWRT_KEEP_PLOT") {
            std::fs::copy(&path, keep).unwrap();
        }
    }
}
