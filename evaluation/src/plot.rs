//! Small SVG line charts for results: a person would rather look at a curve than read it.

use std::fmt::Write;

/// One line of a chart.
pub struct Series {
    pub label: String,
    pub points: Vec<(f64, f64)>,
}

const COLOURS: [&str; 8] = ["#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#17becf"];

/// A line chart with axes, ticks, a legend; `y` spans `[y_min, y_max]`.
pub fn line_chart(
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[Series],
    y_range: (f64, f64),
    log_x: bool,
) -> String {
    let xs: Vec<f64> = series.iter().flat_map(|s| s.points.iter().map(|p| p.0)).collect();
    let area = Area::new(&xs, y_range, log_x);
    let (w, h, right, left) = (area.w, area.h, area.right, area.left);
    let mut svg = String::new();
    let _ = write!(
        svg,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" font-family="sans-serif" font-size="12"><rect width="100%" height="100%" fill="white"/>"#
    );
    let _ = write!(
        svg,
        r#"<text x="{}" y="22" font-size="15" text-anchor="middle">{title}</text>"#,
        (w - right + left) / 2.0
    );
    area.write_grid(&mut svg, &xs);
    area.write_axes(&mut svg, x_label, y_label);
    for (i, s) in series.iter().enumerate() {
        area.write_series(&mut svg, i, s);
    }
    svg.push_str("</svg>\n");
    svg
}

/// The chart's geometry (pixels) and its data-to-pixel scales.
struct Area {
    w: f64,
    h: f64,
    left: f64,
    right: f64,
    top: f64,
    bottom: f64,
    x_min: f64,
    x_span: f64,
    y_range: (f64, f64),
    log_x: bool,
}

impl Area {
    fn new(xs: &[f64], y_range: (f64, f64), log_x: bool) -> Area {
        let (w, h, left, right, top, bottom) = (720.0, 420.0, 70.0, 200.0, 40.0, 50.0);
        let tx = |x: f64| if log_x { x.max(1e-9).ln() } else { x };
        let (x_min, x_max) = xs.iter().fold((f64::MAX, f64::MIN), |(a, b), &x| (a.min(tx(x)), b.max(tx(x))));
        let x_span = if x_max > x_min { x_max - x_min } else { 1.0 };
        Area { w, h, left, right, top, bottom, x_min, x_span, y_range, log_x }
    }

    fn tx(&self, x: f64) -> f64 {
        if self.log_x {
            x.max(1e-9).ln()
        } else {
            x
        }
    }

    fn px(&self, x: f64) -> f64 {
        self.left + (self.tx(x) - self.x_min) / self.x_span * (self.w - self.left - self.right)
    }

    fn py(&self, y: f64) -> f64 {
        let (y_min, y_max) = self.y_range;
        self.top + (1.0 - (y - y_min) / (y_max - y_min)) * (self.h - self.top - self.bottom)
    }

    /// Horizontal grid lines with their values, and a tick label under every distinct x.
    fn write_grid(&self, svg: &mut String, xs: &[f64]) {
        let (left, w, right, h, bottom) = (self.left, self.w, self.right, self.h, self.bottom);
        for i in 0..=5 {
            let y = self.y_range.0 + (self.y_range.1 - self.y_range.0) * i as f64 / 5.0;
            let _ = write!(
                svg,
                r##"<line x1="{left}" x2="{}" y1="{py}" y2="{py}" stroke="#ddd"/><text x="{}" y="{}" text-anchor="end">{y:.2}</text>"##,
                w - right,
                left - 6.0,
                self.py(y) + 4.0,
                py = self.py(y)
            );
        }
        let mut ticks: Vec<f64> = xs.to_vec();
        ticks.sort_by(|a, b| a.total_cmp(b));
        ticks.dedup();
        for x in ticks {
            let _ = write!(
                svg,
                r#"<text x="{}" y="{}" text-anchor="middle">{}</text>"#,
                self.px(x),
                h - bottom + 18.0,
                if x.fract() == 0.0 { format!("{x:.0}") } else { format!("{x:.2}") }
            );
        }
    }

    /// The two axes and their labels.
    fn write_axes(&self, svg: &mut String, x_label: &str, y_label: &str) {
        let (left, w, right, h, top, bottom) = (self.left, self.w, self.right, self.h, self.top, self.bottom);
        let _ = write!(
            svg,
            r#"<line x1="{left}" x2="{left}" y1="{top}" y2="{}" stroke="black"/><line x1="{left}" x2="{}" y1="{}" y2="{}" stroke="black"/>"#,
            h - bottom,
            w - right,
            h - bottom,
            h - bottom
        );
        let _ = write!(
            svg,
            r#"<text x="{}" y="{}" text-anchor="middle">{x_label}</text>"#,
            (w - right + left) / 2.0,
            h - 10.0
        );
        let _ = write!(
            svg,
            r#"<text x="16" y="{}" text-anchor="middle" transform="rotate(-90 16 {})">{y_label}</text>"#,
            (h - bottom + top) / 2.0,
            (h - bottom + top) / 2.0
        );
    }

    /// Series `i`: its line, its points and its legend entry.
    fn write_series(&self, svg: &mut String, i: usize, s: &Series) {
        let (w, right, top) = (self.w, self.right, self.top);
        let colour = COLOURS[i % COLOURS.len()];
        let path: Vec<String> =
            s.points.iter().map(|(x, y)| format!("{:.1},{:.1}", self.px(*x), self.py(*y))).collect();
        let _ =
            write!(svg, r#"<polyline fill="none" stroke="{colour}" stroke-width="2" points="{}"/>"#, path.join(" "));
        for (x, y) in &s.points {
            let _ = write!(svg, r#"<circle cx="{:.1}" cy="{:.1}" r="3" fill="{colour}"/>"#, self.px(*x), self.py(*y));
        }
        let ly = top + 10.0 + 18.0 * i as f64;
        let _ = write!(
            svg,
            r#"<line x1="{}" x2="{}" y1="{ly}" y2="{ly}" stroke="{colour}" stroke-width="2"/><text x="{}" y="{}">{}</text>"#,
            w - right + 10.0,
            w - right + 30.0,
            w - right + 35.0,
            ly + 4.0,
            s.label
        );
    }
}
