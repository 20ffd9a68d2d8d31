//! A robustness sweep as a picture: success rate against one physical parameter,
//! one line per policy with its Wilson 95 % band shaded round it, a dashed mark at
//! the scenario's own value, and a legend of the policies below. Drawn with
//! `plotters` on [`crate::canvas`], labels in [`crate::text`]; writes only the PNG it
//! is asked for.

use std::path::Path;

use haptic_common::Image;
use plotters::prelude::*;

use crate::canvas::{self, BG, FAINT, GRID, INK, palette, rgb};
use crate::error::{Result, VizError};
use crate::text::{HPos, Label, VPos, font, text_size};

const PLOT_W: u32 = 520;
const PLOT_H: u32 = 300;
const LEFT: u32 = 70;
const RIGHT: u32 = 28;
const TOP: u32 = 60;
const X_AXIS_H: u32 = 50;
const LEGEND_ROW: u32 = 22;
const BOTTOM: u32 = 12;

/// One policy's line: `(value, rate, wilson_lo, wilson_hi)` per level, rates in 0..1.
#[derive(Debug, Clone, PartialEq)]
pub struct SweepLine {
    /// The policy, in the legend.
    pub label: String,
    /// The levels in value order.
    pub points: Vec<(f64, f64, f64, f64)>,
}

/// A sweep chart: one parameter, the policies' lines.
#[derive(Debug, Clone, PartialEq)]
pub struct SweepChart {
    /// Drawn above the plot.
    pub title: String,
    /// A line under the title (trials per point, tasks).
    pub subtitle: String,
    /// The x axis's description (the parameter and its unit).
    pub x_desc: String,
    /// The scenario's own value, marked with a dashed line (1 for a multiplier).
    pub nominal: Option<f64>,
    /// The lines.
    pub lines: Vec<SweepLine>,
}

/// Draws the chart.
pub fn draw(c: &SweepChart) -> Result<Image> {
    let xs: Vec<f64> = c
        .lines
        .iter()
        .flat_map(|l| l.points.iter().map(|p| p.0))
        .collect();
    if xs.is_empty() {
        return Err(VizError::Invalid(format!("{}: no point to draw", c.title)));
    }
    if c.lines
        .iter()
        .flat_map(|l| &l.points)
        .any(|p| ![p.0, p.1, p.2, p.3].iter().all(|v| v.is_finite()))
    {
        return Err(VizError::Invalid(format!(
            "{}: a point is not finite",
            c.title
        )));
    }
    let width = LEFT + PLOT_W + RIGHT;
    // the legend: entries left to right, wrapping
    let mut legend = vec![];
    let (mut x, mut y) = (LEFT, TOP + PLOT_H + X_AXIS_H + 6);
    for l in &c.lines {
        let w = 26 + text_size(&l.label, 13.0)?.0 + 24;
        if x > LEFT && x + w > width - RIGHT {
            (x, y) = (LEFT, y + LEGEND_ROW);
        }
        legend.push((x, y));
        x += w;
    }
    let height = legend.last().map_or(y, |p| p.1 + LEGEND_ROW) + BOTTOM;
    canvas::paint(width, height, |root| {
        let mid = (HPos::Center, VPos::Center);
        let centre = (LEFT + PLOT_W / 2) as i32;
        root.draw(&Label::new(&c.title, (centre, 18), 17.0, INK, mid))?;
        root.draw(&Label::new(&c.subtitle, (centre, 40), 13.0, FAINT, mid))?;
        let (lo, hi) = xs
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
                (a.min(x), b.max(x))
            });
        let pad = if hi > lo { 0.04 * (hi - lo) } else { 0.5 };
        let (x0, x1) = (lo - pad, hi + pad);
        let area = root.margin(TOP, height - TOP - PLOT_H - X_AXIS_H, 8, RIGHT);
        let mut chart = ChartBuilder::on(&area)
            .y_label_area_size(LEFT)
            .x_label_area_size(X_AXIS_H)
            .build_cartesian_2d(x0..x1, 0f64..1.0)?;
        chart
            .configure_mesh()
            .x_labels(7)
            .y_labels(6)
            .max_light_lines(0)
            .y_label_formatter(&|y| format!("{:.0}", 100.0 * y))
            .x_desc(c.x_desc.as_str())
            .y_desc("success (%)")
            .axis_desc_style(font(13.0).color(&rgb(INK)))
            .label_style(font(12.0).color(&rgb(INK)))
            .bold_line_style(rgb(GRID))
            .axis_style(rgb(INK))
            .draw()?;
        if let Some(n) = c.nominal.filter(|n| *n >= x0 && *n <= x1) {
            // dashed: every other of 30 segments
            for k in (0..30).step_by(2) {
                let (a, b) = (k as f64 / 30.0, (k + 1) as f64 / 30.0);
                chart.draw_series(LineSeries::new(
                    [(n, a), (n, b)],
                    rgb(FAINT).stroke_width(1),
                ))?;
            }
        }
        for (i, l) in c.lines.iter().enumerate() {
            let col = palette(i);
            // the band: the interval's polygon, a light tint of the line's colour
            let tint = |c: u8, bg: u8| ((c as u16 + 3 * bg as u16) / 4) as u8;
            let band = RGBColor(
                tint(col[0], BG[0]),
                tint(col[1], BG[1]),
                tint(col[2], BG[2]),
            );
            if l.points.len() >= 2 {
                let mut poly: Vec<(f64, f64)> = l.points.iter().map(|p| (p.0, p.3)).collect();
                poly.extend(l.points.iter().rev().map(|p| (p.0, p.2)));
                chart.draw_series([Polygon::new(poly, band.mix(0.6).filled())])?;
            }
            for p in &l.points {
                chart.draw_series(LineSeries::new(
                    [(p.0, p.2), (p.0, p.3)],
                    band.stroke_width(2),
                ))?;
            }
        }
        for (i, l) in c.lines.iter().enumerate() {
            let col = rgb(palette(i));
            chart.draw_series(LineSeries::new(
                l.points.iter().map(|p| (p.0, p.1)),
                col.stroke_width(2),
            ))?;
            chart.draw_series(
                l.points
                    .iter()
                    .map(|p| Circle::new((p.0, p.1), 3, col.filled())),
            )?;
        }
        for (l, &(x, y)) in c
            .lines
            .iter()
            .zip(&legend)
            .enumerate()
            .map(|(i, (l, p))| ((i, l), p))
        {
            let (i, l) = l;
            let (x, y) = (x as i32, (y + LEGEND_ROW / 2) as i32);
            root.draw(&canvas::block(x, y - 1, x + 20, y + 2, palette(i)))?;
            root.draw(&Label::new(
                &l.label,
                (x + 26, y),
                13.0,
                INK,
                (HPos::Left, VPos::Center),
            ))?;
        }
        Ok(())
    })
}

/// Draws the chart and writes it as a PNG file (atomically).
pub fn write_png(c: &SweepChart, path: &Path) -> Result<()> {
    Ok(draw(c)?.save_png(path)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn chart(lines: usize) -> SweepChart {
        SweepChart {
            title: "strength".into(),
            subtitle: "60 trials a point".into(),
            x_desc: "strength (x the scenario's)".into(),
            nominal: Some(1.0),
            lines: (0..lines)
                .map(|i| SweepLine {
                    label: format!("policy {i}"),
                    points: (0..5)
                        .map(|k| {
                            let r = 0.1 + 0.15 * k as f64;
                            (0.6 + 0.2 * k as f64, r, r - 0.1, r + 0.1)
                        })
                        .collect(),
                })
                .collect(),
        }
    }

    #[test]
    fn draws_each_policy_in_its_colour_and_refuses_nothing_or_nan() {
        let img = draw(&chart(2)).unwrap();
        for i in 0..2 {
            let c = palette(i);
            assert!(
                img.rgb.chunks(3).any(|p| p == c),
                "policy {i}'s colour is on the picture"
            );
        }
        assert!(
            !draw(&chart(1))
                .unwrap()
                .rgb
                .chunks(3)
                .any(|p| p == palette(1))
        );
        let e = draw(&chart(0)).unwrap_err().to_string();
        assert!(e.contains("no point"), "{e}");
        let mut bad = chart(1);
        bad.lines[0].points[2].1 = f64::NAN;
        assert!(draw(&bad).unwrap_err().to_string().contains("not finite"));
    }

    #[test]
    fn a_rising_line_is_drawn_from_bottom_left_to_top_right() {
        let img = draw(&chart(1)).unwrap();
        let c = palette(0);
        let (w, h) = (img.width as usize, img.height as usize);
        let inked: Vec<(usize, usize)> = (0..w * h)
            .filter(|i| img.rgb[3 * i..3 * i + 3] == c)
            .map(|i| (i % w, i / w))
            .filter(|&(_, y)| y < (TOP + PLOT_H) as usize)
            .collect();
        let left = inked.iter().min_by_key(|p| p.0).unwrap();
        let right = inked.iter().max_by_key(|p| p.0).unwrap();
        assert!(
            left.1 > right.1,
            "left end {left:?} is lower than the right {right:?}"
        );
    }
}
