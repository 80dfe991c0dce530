//! A labelled heat map (confusion matrices).

use plotters::prelude::*;

/// Draws `value(row, col)` as a grid of shaded, numbered cells.
pub fn heatmap(
    path: &std::path::Path,
    title: &str,
    rows: &[String],
    cols: &[String],
    value: &dyn Fn(&str, &str) -> usize,
) -> Result<(), Box<dyn std::error::Error>> {
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir)?;
    }
    crate::register_font();
    let cell = 44i32;
    let (left, top) = (150i32, 150i32);
    let width = (left + cell * cols.len() as i32 + 20) as u32;
    let height = (top + cell * rows.len() as i32 + 20) as u32;
    let root = BitMapBackend::new(path, (width, height)).into_drawing_area();
    root.fill(&WHITE)?;
    root.draw(&Text::new(title.to_string(), (10, 10), ("sans-serif", 18)))?;
    let row_totals: Vec<usize> = rows
        .iter()
        .map(|r| cols.iter().map(|c| value(r, c)).sum())
        .collect();
    for (j, c) in cols.iter().enumerate() {
        let style = TextStyle::from(("sans-serif", 13)).transform(FontTransform::Rotate270);
        root.draw(&Text::new(
            c.clone(),
            (left + j as i32 * cell + cell / 2 - 6, top - 8),
            style,
        ))?;
    }
    for (i, r) in rows.iter().enumerate() {
        let y = top + i as i32 * cell;
        root.draw(&Text::new(
            r.clone(),
            (10, y + cell / 2 - 7),
            ("sans-serif", 13),
        ))?;
        for (j, c) in cols.iter().enumerate() {
            let x = left + j as i32 * cell;
            let n = value(r, c);
            let share = if row_totals[i] > 0 {
                n as f64 / row_totals[i] as f64
            } else {
                0.0
            };
            let shade = (255.0 * (1.0 - share)) as u8;
            root.draw(&Rectangle::new(
                [(x, y), (x + cell, y + cell)],
                RGBColor(shade, shade, 255).filled(),
            ))?;
            root.draw(&Rectangle::new(
                [(x, y), (x + cell, y + cell)],
                RGBColor(200, 200, 200),
            ))?;
            if n > 0 {
                let color = if share > 0.5 { WHITE } else { BLACK };
                root.draw(&Text::new(
                    n.to_string(),
                    (x + 8, y + cell / 2 - 7),
                    ("sans-serif", 14).into_font().color(&color),
                ))?;
            }
        }
    }
    root.present()?;
    Ok(())
}
