//! A training run's loss curve.

use std::path::Path;

use plotters::prelude::*;

use crate::PALETTE;

/// One epoch's losses.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LossPoint {
    /// The epoch, from 0.
    pub epoch: usize,
    /// Mean training loss.
    pub train: f64,
    /// Validation loss, when there was a validation split.
    pub val: Option<f64>,
}

/// The loss curve of a run, train and validation, on a log scale.
pub fn losses(path: &Path, history: &[LossPoint]) -> Result<(), Box<dyn std::error::Error>> {
    crate::register_font();
    let root = BitMapBackend::new(path, (900, 540)).into_drawing_area();
    root.fill(&WHITE)?;
    let values = history
        .iter()
        .flat_map(|r| std::iter::once(r.train).chain(r.val));
    let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
        (lo.min(v), hi.max(v))
    });
    let (lo, hi) = if lo.is_finite() && lo > 0.0 {
        (lo * 0.8, hi * 1.25)
    } else {
        (1e-4, 1.0)
    };
    let epochs = history.last().map_or(1, |r| r.epoch + 1) as f64;
    let mut chart = ChartBuilder::on(&root)
        .caption("diffusion loss (ε-MSE)", ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(64)
        .build_cartesian_2d(0f64..epochs, (lo..hi).log_scale())?;
    chart
        .configure_mesh()
        .x_desc("epoch")
        .y_desc("loss")
        .draw()?;
    chart
        .draw_series(LineSeries::new(
            history.iter().map(|r| (r.epoch as f64 + 1.0, r.train)),
            &PALETTE[0],
        ))?
        .label("train")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], PALETTE[0]));
    if history.iter().any(|r| r.val.is_some()) {
        chart
            .draw_series(LineSeries::new(
                history
                    .iter()
                    .filter_map(|r| r.val.map(|v| (r.epoch as f64 + 1.0, v))),
                &PALETTE[1],
            ))?
            .label("validation")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], PALETTE[1]));
    }
    chart.configure_series_labels().border_style(BLACK).draw()?;
    root.present()?;
    Ok(())
}
