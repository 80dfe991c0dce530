//! DROM plots: the PNG figures the commands write (a skill's trajectories, a training
//! run's loss curve, a router's confusion matrix), drawn with plotters and an embedded
//! DejaVu font, so nothing depends on the system's fonts.
#![deny(missing_docs)]

mod heatmap;
mod losses;
mod trajectories;

pub use heatmap::heatmap;
pub use losses::{LossPoint, losses};
pub use plotters::style::{BLACK, RGBColor};
pub use trajectories::{Curve, GREY, PALETTE, trajectories};

/// Registers the embedded font as `sans-serif`; registering twice is harmless.
fn register_font() {
    let _ = plotters::style::register_font(
        "sans-serif",
        plotters::style::FontStyle::Normal,
        dejavu::sans::regular(),
    );
}
