//! Learning curves as PNG: success rate (y, 0–100 %) against env steps (x), one coloured
//! line per series, with axis ticks and a legend in a small built-in pixel font.

use std::path::Path;

use praxis_actor::render::Image;

/// One curve: a label and (env steps, success rate in [0, 1]) points.
#[derive(Debug, Clone)]
pub struct Series {
    pub label: String,
    pub points: Vec<(f64, f64)>,
    /// Optional spread (e.g. min/max over seeds) drawn as a lighter band.
    pub band: Vec<(f64, f64, f64)>,
}

const COLOURS: [[u8; 3]; 8] =
    [[31, 119, 180], [214, 39, 40], [44, 160, 44], [255, 127, 14], [148, 103, 189], [140, 86, 75], [227, 119, 194], [23, 190, 207]];

/// 3×5 glyphs, rows top to bottom, 3 bits per row (MSB = left).
fn glyph(c: char) -> Option<[u8; 5]> {
    Some(match c.to_ascii_lowercase() {
        '0' => [7, 5, 5, 5, 7],
        '1' => [2, 6, 2, 2, 7],
        '2' => [7, 1, 7, 4, 7],
        '3' => [7, 1, 3, 1, 7],
        '4' => [5, 5, 7, 1, 1],
        '5' => [7, 4, 7, 1, 7],
        '6' => [7, 4, 7, 5, 7],
        '7' => [7, 1, 2, 2, 2],
        '8' => [7, 5, 7, 5, 7],
        '9' => [7, 5, 7, 1, 7],
        'a' => [2, 5, 7, 5, 5],
        'b' => [6, 5, 6, 5, 6],
        'c' => [3, 4, 4, 4, 3],
        'd' => [6, 5, 5, 5, 6],
        'e' => [7, 4, 6, 4, 7],
        'f' => [7, 4, 6, 4, 4],
        'g' => [3, 4, 5, 5, 3],
        'h' => [5, 5, 7, 5, 5],
        'i' => [7, 2, 2, 2, 7],
        'j' => [1, 1, 1, 5, 2],
        'k' => [5, 5, 6, 5, 5],
        'l' => [4, 4, 4, 4, 7],
        'm' => [5, 7, 7, 5, 5],
        'n' => [6, 5, 5, 5, 5],
        'o' => [2, 5, 5, 5, 2],
        'p' => [6, 5, 6, 4, 4],
        'q' => [2, 5, 5, 6, 3],
        'r' => [6, 5, 6, 5, 5],
        's' => [3, 4, 2, 1, 6],
        't' => [7, 2, 2, 2, 2],
        'u' => [5, 5, 5, 5, 7],
        'v' => [5, 5, 5, 5, 2],
        'w' => [5, 5, 7, 7, 5],
        'x' => [5, 5, 2, 5, 5],
        'y' => [5, 5, 2, 2, 2],
        'z' => [7, 1, 2, 4, 7],
        '.' => [0, 0, 0, 0, 2],
        '-' => [0, 0, 7, 0, 0],
        '_' => [0, 0, 0, 0, 7],
        '%' => [5, 1, 2, 4, 5],
        '/' => [1, 1, 2, 4, 4],
        ' ' => [0; 5],
        _ => return None,
    })
}

/// Draws `text` with its top-left corner at (x, y), each font pixel `scale` pixels wide.
pub fn text(image: &mut Image, x: i64, y: i64, text: &str, scale: i64, colour: [u8; 3]) {
    for (i, c) in text.chars().enumerate() {
        let Some(rows) = glyph(c) else { continue };
        for (row, bits) in rows.iter().enumerate() {
            for col in 0..3 {
                if bits & (4 >> col) != 0 {
                    for dy in 0..scale {
                        for dx in 0..scale {
                            put(image, x + (i as i64 * 4 + col) * scale + dx, y + row as i64 * scale + dy, colour);
                        }
                    }
                }
            }
        }
    }
}

fn put(image: &mut Image, x: i64, y: i64, colour: [u8; 3]) {
    if x >= 0 && y >= 0 && (x as usize) < image.width && (y as usize) < image.height {
        let i = (y as usize * image.width + x as usize) * 3;
        image.pixels[i..i + 3].copy_from_slice(&colour);
    }
}

fn line(image: &mut Image, (x0, y0): (f64, f64), (x1, y1): (f64, f64), width: i64, colour: [u8; 3]) {
    let steps = ((x1 - x0).abs().max((y1 - y0).abs()).ceil() as i64).max(1);
    for s in 0..=steps {
        let t = s as f64 / steps as f64;
        let (x, y) = ((x0 + t * (x1 - x0)).round() as i64, (y0 + t * (y1 - y0)).round() as i64);
        for dy in -(width / 2)..=(width / 2) {
            for dx in -(width / 2)..=(width / 2) {
                put(image, x + dx, y + dy, colour);
            }
        }
    }
}

fn lighter(colour: [u8; 3]) -> [u8; 3] {
    colour.map(|c| (u16::from(c) + 3 * 255).div_euclid(4) as u8)
}

/// A compact tick label: 1200 → "1.2k", 250000 → "250k", 2e6 → "2m".
fn si(value: f64) -> String {
    let (scaled, unit) = if value >= 1e6 {
        (value / 1e6, "m")
    } else if value >= 1e3 {
        (value / 1e3, "k")
    } else {
        (value, "")
    };
    let digits = if scaled >= 10.0 || scaled.fract() == 0.0 { 0 } else { 1 };
    format!("{scaled:.digits$}{unit}")
}

/// Success rate against env steps for every series, as a PNG; `title` is drawn above.
pub fn learning_curves(title: &str, series: &[Series]) -> Vec<u8> {
    learning_curves_image(title, series).to_png()
}

/// Plot size and margins (left, right, top, bottom), in pixels.
const PLOT_SIZE: (usize, usize) = (900, 560);
const MARGINS: (f64, f64, f64, f64) = (70.0, 20.0, 50.0, 60.0);

/// [`learning_curves`] before encoding.
fn learning_curves_image(title: &str, series: &[Series]) -> Image {
    let (width, height) = PLOT_SIZE;
    let (left, right, top, bottom) = MARGINS;
    let mut image = Image::new(width, height, [255, 255, 255]);
    let x_max = series.iter().flat_map(|s| s.points.iter().map(|p| p.0)).fold(1.0, f64::max);
    let plot_w = width as f64 - left - right;
    let plot_h = height as f64 - top - bottom;
    let to_px = |x: f64, y: f64| (left + x / x_max * plot_w, top + (1.0 - y.clamp(0.0, 1.0)) * plot_h);
    let grey = [210, 210, 210];
    let ink = [40, 40, 40];
    for tick in 0..=5 {
        let y = tick as f64 / 5.0;
        let (_, py) = to_px(0.0, y);
        line(&mut image, (left, py), (left + plot_w, py), 1, grey);
        text(&mut image, 14, py as i64 - 5, &format!("{}%", tick * 20), 2, ink);
    }
    for tick in 0..=5 {
        let x = x_max * tick as f64 / 5.0;
        let (px, _) = to_px(x, 0.0);
        line(&mut image, (px, top), (px, top + plot_h), 1, grey);
        text(&mut image, px as i64 - 10, (top + plot_h + 10.0) as i64, &si(x), 2, ink);
    }
    line(&mut image, (left, top), (left, top + plot_h), 2, ink);
    line(&mut image, (left, top + plot_h), (left + plot_w, top + plot_h), 2, ink);
    text(&mut image, (left + plot_w / 2.0 - 40.0) as i64, (height as f64 - 24.0) as i64, "env steps", 2, ink);
    text(&mut image, left as i64, 14, title, 3, ink);
    for (i, s) in series.iter().enumerate() {
        let colour = COLOURS[i % COLOURS.len()];
        let band = lighter(colour);
        for &(x, lo, hi) in &s.band {
            let (px, py_lo) = to_px(x, lo);
            let (_, py_hi) = to_px(x, hi);
            line(&mut image, (px, py_hi), (px, py_lo), 3, band);
        }
    }
    for (i, s) in series.iter().enumerate() {
        let colour = COLOURS[i % COLOURS.len()];
        for pair in s.points.windows(2) {
            line(&mut image, to_px(pair[0].0, pair[0].1), to_px(pair[1].0, pair[1].1), 3, colour);
        }
        if let [only] = s.points.as_slice() {
            let (px, py) = to_px(only.0, only.1);
            line(&mut image, (px - 3.0, py), (px + 3.0, py), 5, colour);
        }
        let ly = top as i64 + 8 + i as i64 * 18;
        let lx = (left + plot_w) as i64 - 200;
        line(&mut image, (lx as f64, ly as f64 + 5.0), (lx as f64 + 24.0, ly as f64 + 5.0), 4, colour);
        text(&mut image, lx + 32, ly, &s.label, 2, ink);
    }
    image
}

/// Reads (total_env_steps, success_rate) of a run's metrics.csv.
pub fn read_curve(run_dir: &Path) -> anyhow::Result<Vec<(f64, f64)>> {
    let rows = praxis_proto::metrics::read(&run_dir.join("metrics.csv")).map_err(anyhow::Error::msg)?;
    Ok(rows.iter().map(|row| (row.total_env_steps as f64, row.success_rate)).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_plot_is_a_png_with_the_lines_in_their_colours() {
        let series = vec![
            Series { label: "dsr".into(), points: vec![(0.0, 0.1), (5000.0, 0.9)], band: vec![(5000.0, 0.8, 1.0)] },
            Series { label: "ppo".into(), points: vec![(0.0, 0.0), (5000.0, 0.05)], band: vec![] },
        ];
        let image = learning_curves_image("slippery_push", &series);
        let at = |x: f64, y: f64| {
            // The same mapping as the plot: x over [0, 5000], y over [0, 1].
            let (left, right, top, bottom) = MARGINS;
            let px = left + x / 5000.0 * (PLOT_SIZE.0 as f64 - left - right);
            let py = top + (1.0 - y) * (PLOT_SIZE.1 as f64 - top - bottom);
            let i = (py as usize * image.width + px as usize) * 3;
            [image.pixels[i], image.pixels[i + 1], image.pixels[i + 2]]
        };
        // Each line passes through its own points' midpoint in its own colour, and the
        // other line does not cross there.
        assert_eq!(at(2500.0, 0.5), COLOURS[0], "dsr's line at its midpoint");
        assert_eq!(at(2500.0, 0.025), COLOURS[1], "ppo's line at its midpoint");
        assert_eq!(at(1500.0, 0.9), [255, 255, 255], "background away from every line");
        // dsr's spread at 5000 steps is a lighter band between 80 % and 100 %.
        assert_eq!(at(4999.0, 0.85), lighter(COLOURS[0]));
        let count = |colour: [u8; 3]| image.pixels.chunks(3).filter(|p| *p == colour).count();
        assert!(count(COLOURS[0]) > 500 && count(COLOURS[1]) > 500, "{} {}", count(COLOURS[0]), count(COLOURS[1]));
        assert_eq!(count(COLOURS[2]), 0, "two series use two colours");
        let png = learning_curves("slippery_push", &series);
        assert_eq!(&png[1..4], b"PNG");
        assert_eq!(si(1200.0), "1.2k");
        assert_eq!(si(250_000.0), "250k");
        assert_eq!(si(2e6), "2m");
        assert!("abcdefghijklmnopqrstuvwxyz0123456789._-%/".chars().all(|c| glyph(c).is_some()));
    }
}
