//! The success-rate bar chart, like the paper's figure: one group of bars per task
//! (and the mean), one bar per model, each with its Wilson 95 % interval as an error
//! bar and its percentage above; a legend of the models below.

use std::path::Path;

use super::EvalReport;
use super::font::{Canvas, GLYPH_H, text_width};
use crate::error::Result;

/// Bar colours, one per model (cycled past eight).
pub(super) const PALETTE: [[u8; 3]; 8] = [
    [76, 114, 176],
    [221, 132, 82],
    [85, 168, 104],
    [196, 78, 82],
    [129, 114, 179],
    [147, 120, 96],
    [218, 139, 195],
    [140, 140, 140],
];
pub(super) const WHITE: [u8; 3] = [255, 255, 255];
pub(super) const BLACK: [u8; 3] = [20, 20, 20];
pub(super) const GRID: [u8; 3] = [225, 225, 225];

/// Layout (px).
const LEFT: usize = 70;
const RIGHT: usize = 24;
const TOP: usize = 56;
const PLOT_H: usize = 320;
const BAR_W: usize = 26;
const GROUP_GAP: usize = 40;
const LEGEND_ROW: usize = 22;

/// Draws the chart of `report`.
pub fn draw(report: &EvalReport) -> Canvas {
    let models = report.policies.len().max(1);
    let groups = report.tasks.len() + 1; // the tasks, then the mean
    let group_w = models * BAR_W + GROUP_GAP;
    let title = format!(
        "SUCCESS RATE (%), {} TRIALS PER TASK, WILSON 95% CI",
        report.settings.trials
    );
    let legend_per_row = 3;
    let legend_rows = models.div_ceil(legend_per_row);
    let width = (LEFT + groups * group_w + RIGHT).max(text_width(&title, 2) + 2 * LEFT);
    let height = TOP + PLOT_H + 40 + legend_rows * LEGEND_ROW + 16;
    let mut c = Canvas::new(width, height, WHITE);
    c.text(LEFT, 18, &title, 2, BLACK);
    let y_of = |rate: f64| -> usize {
        TOP + PLOT_H - (rate.clamp(0.0, 1.0) * PLOT_H as f64).round() as usize
    };
    // grid and y axis labels every 20 %
    for k in 0..=5 {
        let y = y_of(k as f64 / 5.0);
        c.fill(LEFT, y, LEFT + groups * group_w, y + 1, GRID);
        let label = format!("{}", 20 * k);
        c.text(
            LEFT - 8 - text_width(&label, 2),
            y - GLYPH_H,
            &label,
            2,
            BLACK,
        );
    }
    c.fill(LEFT - 2, TOP, LEFT, TOP + PLOT_H + 1, BLACK);
    c.fill(
        LEFT - 2,
        TOP + PLOT_H,
        LEFT + groups * group_w,
        TOP + PLOT_H + 2,
        BLACK,
    );
    for g in 0..groups {
        let x0 = LEFT + g * group_w + GROUP_GAP / 2;
        let name = report
            .tasks
            .get(g)
            .map_or("MEAN".to_string(), |t| t.clone());
        let lw = text_width(&name, 2);
        let centre = x0 + models * BAR_W / 2;
        c.text(
            centre.saturating_sub(lw / 2),
            TOP + PLOT_H + 10,
            &name,
            2,
            BLACK,
        );
        for (m, policy) in report.policies.iter().enumerate() {
            let (rate, ci) = match report.tasks.get(g) {
                Some(t) => match report.cell(policy, t) {
                    Some(cell) => (cell.rate, Some((cell.wilson_lo, cell.wilson_hi))),
                    None => continue,
                },
                None => (report.means[m].rate, None),
            };
            let bx = x0 + m * BAR_W;
            let colour = PALETTE[m % PALETTE.len()];
            c.fill(bx + 2, y_of(rate), bx + BAR_W - 2, TOP + PLOT_H, colour);
            if let Some((lo, hi)) = ci {
                let mid = bx + BAR_W / 2;
                let (ylo, yhi) = (y_of(lo), y_of(hi));
                c.fill(mid - 1, yhi, mid + 1, ylo + 1, BLACK);
                c.fill(mid - 5, yhi, mid + 5, yhi + 2, BLACK);
                c.fill(mid - 5, ylo.saturating_sub(1), mid + 5, ylo + 1, BLACK);
            }
            let label = format!("{:.0}", 100.0 * rate);
            let top = ci.map_or(y_of(rate), |(_, hi)| y_of(hi).min(y_of(rate)));
            let lw = text_width(&label, 1);
            c.text(
                (bx + BAR_W / 2).saturating_sub(lw / 2),
                top.saturating_sub(GLYPH_H + 4),
                &label,
                1,
                BLACK,
            );
        }
    }
    // legend
    let ly = TOP + PLOT_H + 40;
    let col_w = (width - LEFT) / legend_per_row;
    for (m, policy) in report.policies.iter().enumerate() {
        let x = LEFT + (m % legend_per_row) * col_w;
        let y = ly + (m / legend_per_row) * LEGEND_ROW;
        c.fill(x, y, x + 14, y + 14, PALETTE[m % PALETTE.len()]);
        c.text(x + 20, y, policy, 2, BLACK);
    }
    c
}

/// Draws the chart and writes it as a PNG file (atomically).
pub fn write_png(report: &EvalReport, path: &Path) -> Result<()> {
    draw(report).save_png(path)
}
