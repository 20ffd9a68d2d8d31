//! Force against deflection, as a texture analyser plots a compression test: one
//! panel per object with the twin's squeeze (loading and unloading), the reference
//! curve from the scenario file (dashed), the loosest slip-free hold and LeRobot's
//! gripper force limit as level lines, and the first damage as a mark. Drawn with
//! `plotters` on [`crate::canvas`]; writes only the PNG it is asked for.

use std::path::Path;

use haptic_common::Image;
use plotters::prelude::*;

use crate::canvas::{self, Area, FAINT, GRID, INK, palette, rgb};
use crate::error::{Result, VizError};
use crate::text::{HPos, Label, VPos, font};

const PANEL_W: u32 = 400;
const PANEL_H: u32 = 280;
const LEFT: u32 = 60;
const GAP: u32 = 30;
const TOP: u32 = 64;
const BOTTOM: u32 = 120;
const RIGHT: u32 = 20;

/// One object's squeeze.
#[derive(Debug, Clone, Default)]
pub struct ForcePanel {
    /// The panel's title (the object).
    pub title: String,
    /// A line under the title (the grip window, say).
    pub subtitle: String,
    /// The twin's loading curve: (deflection across, mm; pad force, N).
    pub loading: Vec<(f64, f64)>,
    /// The twin's unloading curve, same units.
    pub unloading: Vec<(f64, f64)>,
    /// The reference curve and its legend label.
    pub reference: Option<(String, Vec<(f64, f64)>)>,
    /// Level lines (label, force N): the hold, the torque limit.
    pub levels: Vec<(String, f64)>,
    /// The first damage (label, deflection mm, force N).
    pub failure: Option<(String, f64, f64)>,
}

/// Draws the panels side by side.
pub fn draw(panels: &[ForcePanel]) -> Result<Image> {
    if panels.is_empty() || panels.iter().all(|p| p.loading.is_empty()) {
        return Err(VizError::Invalid("no squeeze to draw".into()));
    }
    let n = panels.len() as u32;
    let width = n * (LEFT + PANEL_W) + (n - 1) * GAP + RIGHT;
    let height = TOP + PANEL_H + BOTTOM;
    canvas::paint(width, height, |root| {
        for (i, p) in panels.iter().enumerate() {
            panel(root, i as u32 * (LEFT + PANEL_W + GAP), p)?;
        }
        Ok(())
    })
}

/// Draws the panels and writes them as a PNG file (atomically).
pub fn write_png(panels: &[ForcePanel], path: &Path) -> Result<()> {
    Ok(draw(panels)?.save_png(path)?)
}

fn panel(root: &Area, x0: u32, p: &ForcePanel) -> Result<()> {
    let (w, h) = root.dim_in_pixel();
    let centre = (x0 + LEFT + PANEL_W / 2) as i32;
    let mid = (HPos::Center, VPos::Center);
    root.draw(&Label::new(&p.title, (centre, 18), 17.0, INK, mid))?;
    root.draw(&Label::new(&p.subtitle, (centre, 42), 13.0, FAINT, mid))?;
    let curves = p
        .loading
        .iter()
        .chain(&p.unloading)
        .chain(p.reference.iter().flat_map(|r| r.1.iter()));
    let (x_max, y_max) = curves.fold((0.5f64, 1.0f64), |(x, y), &(a, b)| (x.max(a), y.max(b)));
    let y_max = p.levels.iter().fold(y_max, |y, l| y.max(l.1)) * 1.08;
    let x_min = p
        .loading
        .iter()
        .map(|q| q.0)
        .fold(0.0f64, f64::min)
        .max(-1.0);
    let area = root.margin(TOP, h - TOP - PANEL_H - 46, x0, w - x0 - LEFT - PANEL_W);
    let mut chart = ChartBuilder::on(&area)
        .y_label_area_size(LEFT)
        .x_label_area_size(46)
        .build_cartesian_2d(x_min..x_max * 1.05, 0f64..y_max)?;
    chart
        .configure_mesh()
        .x_labels(6)
        .y_labels(6)
        .max_light_lines(0)
        .x_desc("deflection across the object (mm)")
        .y_desc("pad force (N)")
        .axis_desc_style(font(13.0).color(&rgb(INK)))
        .label_style(font(12.0).color(&rgb(INK)))
        .bold_line_style(rgb(GRID))
        .axis_style(rgb(INK))
        .draw()?;
    for (label, y) in &p.levels {
        let col = rgb(FAINT);
        chart.draw_series(LineSeries::new(
            [(x_min, *y), (x_max * 1.05, *y)],
            col.stroke_width(1),
        ))?;
        let at = chart.backend_coord(&(x_min, *y));
        root.draw(&Label::new(
            label,
            (at.0 + 6, at.1 - 8),
            12.0,
            FAINT,
            (HPos::Left, VPos::Center),
        ))?;
    }
    let twin = rgb(palette(0));
    let back = rgb(palette(1));
    let reference = rgb(palette(2));
    if let Some((_, pts)) = &p.reference {
        // dashed: short segments along the reference polyline
        for w in pts.windows(2) {
            let (a, b) = (w[0], w[1]);
            let steps = 24;
            for k in (0..steps).step_by(2) {
                let t0 = k as f64 / steps as f64;
                let t1 = (k + 1) as f64 / steps as f64;
                let lerp = |t: f64| (a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1));
                chart.draw_series(LineSeries::new(
                    [lerp(t0), lerp(t1)],
                    reference.stroke_width(2),
                ))?;
            }
        }
    }
    chart.draw_series(LineSeries::new(
        p.unloading.iter().copied(),
        back.stroke_width(2),
    ))?;
    chart.draw_series(LineSeries::new(
        p.loading.iter().copied(),
        twin.stroke_width(2),
    ))?;
    if let Some((_, x, y)) = &p.failure {
        chart.draw_series([Cross::new((*x, *y), 6, INK_STYLE.stroke_width(2))])?;
    }
    // the legend under the axes
    let mut entries = vec![
        ("twin: loading".to_string(), twin),
        ("twin: unloading".to_string(), back),
    ];
    if let Some((label, _)) = &p.reference {
        entries.push((label.clone(), reference));
    }
    if let Some((label, _, _)) = &p.failure {
        entries.push((format!("x {label}"), rgb(INK)));
    }
    let y0 = (TOP + PANEL_H + 56) as i32;
    for (k, (label, col)) in entries.iter().enumerate() {
        let y = y0 + 16 * k as i32;
        let x = (x0 + LEFT) as i32;
        root.draw(&canvas::block(
            x,
            y - 1,
            x + 18,
            y + 2,
            [col.0, col.1, col.2],
        ))?;
        root.draw(&Label::new(
            label,
            (x + 24, y),
            12.0,
            INK,
            (HPos::Left, VPos::Center),
        ))?;
    }
    Ok(())
}

const INK_STYLE: RGBColor = RGBColor(INK[0], INK[1], INK[2]);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn draws_a_panel_per_object_and_refuses_nothing_to_draw() {
        let p = ForcePanel {
            title: "jar".into(),
            subtitle: "window 6 units".into(),
            loading: vec![(-0.5, 0.0), (0.0, 0.0), (3.0, 9.0), (6.0, 16.0)],
            unloading: vec![(6.0, 16.0), (1.0, 0.0)],
            reference: Some(("estimate".into(), vec![(0.0, 0.0), (3.0, 9.0)])),
            levels: vec![("hold".into(), 1.4), ("limit".into(), 29.4)],
            failure: Some(("dent > 1 mm".into(), 6.0, 16.0)),
        };
        let one = draw(std::slice::from_ref(&p)).unwrap();
        let two = draw(&[p.clone(), p]).unwrap();
        assert!(two.width > one.width);
        // the twin's loading colour is on the picture
        let c = palette(0);
        assert!(
            one.rgb.chunks(3).any(|px| px == c),
            "no loading curve drawn"
        );
        assert!(draw(&[]).is_err());
        assert!(draw(&[ForcePanel::default()]).is_err());
    }
}
