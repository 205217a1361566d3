//! SVG primitives of the figures: panels of time series sharing a time axis, ticks,
//! decimation, escaping.

use std::fmt::Write;

pub struct Series<'a> {
    pub label: &'a str,
    pub color: &'a str,
    pub points: Vec<(f64, f64)>,
    pub step: bool,
}

pub struct Panel<'a> {
    pub ylabel: &'a str,
    pub series: Vec<Series<'a>>,
    /// Fixed y ticks (for q), else automatic.
    pub yticks: Option<Vec<f64>>,
    /// Tick labels as powers of ten (the values are log10 of the data).
    pub log: bool,
    /// Horizontal reference lines (value, label), e.g. thresholds.
    pub hlines: Vec<(f64, String)>,
}

const W: f64 = 900.0;
const PANEL_H: f64 = 200.0;
const LEFT: f64 = 70.0;
const RIGHT: f64 = 20.0;
const TOP: f64 = 40.0;
const GAP: f64 = 30.0;

fn nice_ticks(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    let span = (hi - lo).max(1e-9);
    let raw = span / n as f64;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 2.5, 5.0, 10.0]
        .iter()
        .map(|m| m * mag)
        .find(|s| *s >= raw)
        .unwrap_or(10.0 * mag);
    let mut t = (lo / step).ceil() * step;
    let mut out = vec![];
    while t <= hi + 1e-9 {
        out.push(t);
        t += step;
    }
    out
}

/// Keeps at most `max` points, preserving the extremes of each bucket (so spikes stay visible).
pub fn decimate(points: Vec<(f64, f64)>, max: usize) -> Vec<(f64, f64)> {
    if points.len() <= max {
        return points;
    }
    let bucket = points.len().div_ceil(max / 2);
    let mut out = Vec::with_capacity(max + 2);
    for chunk in points.chunks(bucket) {
        let (mut lo, mut hi) = (chunk[0], chunk[0]);
        for p in chunk {
            if p.1 < lo.1 {
                lo = *p;
            }
            if p.1 > hi.1 {
                hi = *p;
            }
        }
        if lo.0 <= hi.0 {
            out.push(lo);
            out.push(hi);
        } else {
            out.push(hi);
            out.push(lo);
        }
    }
    out
}

pub fn render(title: &str, t_end: f64, panels: Vec<Panel>, marks: &[(f64, String)]) -> String {
    let h = TOP + panels.len() as f64 * (PANEL_H + GAP) + 30.0;
    let mut s = String::new();
    let _ = writeln!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{W}" height="{h}" viewBox="0 0 {W} {h}" font-family="sans-serif" font-size="12">"#
    );
    let _ = writeln!(
        s,
        r#"<rect width="100%" height="100%" fill="white"/><text x="{}" y="22" font-size="15" text-anchor="middle">{}</text>"#,
        W / 2.0,
        xml(title)
    );
    let pw = W - LEFT - RIGHT;
    for (i, panel) in panels.iter().enumerate() {
        let y0 = TOP + i as f64 * (PANEL_H + GAP);
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for se in &panel.series {
            for p in &se.points {
                lo = lo.min(p.1);
                hi = hi.max(p.1);
            }
        }
        if let Some(t) = &panel.yticks {
            lo = lo.min(t[0]);
            hi = hi.max(t[t.len() - 1]);
        }
        for (v, _) in &panel.hlines {
            lo = lo.min(*v);
            hi = hi.max(*v);
        }
        if !lo.is_finite() {
            lo = -1.0;
            hi = 1.0;
        }
        let pad = 0.05 * (hi - lo).max(1e-6);
        let (lo, hi) = (lo - pad, hi + pad);
        let sx = |t: f64| LEFT + pw * t / t_end.max(1e-9);
        let sy = |v: f64| y0 + PANEL_H * (1.0 - (v - lo) / (hi - lo));
        let _ = writeln!(
            s,
            r##"<rect x="{LEFT}" y="{y0}" width="{pw}" height="{PANEL_H}" fill="none" stroke="#444"/>"##
        );
        let yt = panel
            .yticks
            .clone()
            .unwrap_or_else(|| nice_ticks(lo, hi, 5));
        for v in yt {
            let y = sy(v);
            let _ = writeln!(
                s,
                r##"<line x1="{LEFT}" x2="{}" y1="{y:.1}" y2="{y:.1}" stroke="#ddd"/><text x="{}" y="{:.1}" text-anchor="end">{}</text>"##,
                LEFT + pw,
                LEFT - 6.0,
                y + 4.0,
                if panel.log {
                    format!("1e{}", v.round())
                } else {
                    fmt_tick(v)
                }
            );
        }
        for (v, label) in &panel.hlines {
            let y = sy(*v);
            let _ = writeln!(
                s,
                r##"<line x1="{LEFT}" x2="{}" y1="{y:.1}" y2="{y:.1}" stroke="#7a4" stroke-dasharray="6,3"/><text x="{}" y="{:.1}" fill="#574" font-size="10">{}</text>"##,
                LEFT + pw,
                LEFT + 4.0,
                y - 3.0,
                xml(label)
            );
        }
        for t in nice_ticks(0.0, t_end, 10) {
            let x = sx(t);
            let _ = writeln!(
                s,
                r##"<line x1="{x:.1}" x2="{x:.1}" y1="{y0}" y2="{}" stroke="#eee"/><text x="{x:.1}" y="{}" text-anchor="middle">{}</text>"##,
                y0 + PANEL_H,
                y0 + PANEL_H + 14.0,
                fmt_tick(t)
            );
        }
        for (t, _) in marks {
            let x = sx(*t);
            let _ = writeln!(
                s,
                r##"<line x1="{x:.1}" x2="{x:.1}" y1="{y0}" y2="{}" stroke="#c66" stroke-dasharray="3,3" stroke-width="0.8"/>"##,
                y0 + PANEL_H
            );
        }
        let _ = writeln!(
            s,
            r#"<text x="18" y="{:.1}" transform="rotate(-90 18 {:.1})" text-anchor="middle">{}</text>"#,
            y0 + PANEL_H / 2.0,
            y0 + PANEL_H / 2.0,
            xml(panel.ylabel)
        );
        for (k, se) in panel.series.iter().enumerate() {
            let mut d = String::new();
            let mut last: Option<(f64, f64)> = None;
            for &(t, v) in &se.points {
                let (x, y) = (sx(t), sy(v));
                match last {
                    None => {
                        let _ = write!(d, "M{x:.1},{y:.1}");
                    }
                    Some((_, ly)) if se.step => {
                        let _ = write!(d, "L{x:.1},{ly:.1}L{x:.1},{y:.1}");
                    }
                    Some(_) => {
                        let _ = write!(d, "L{x:.1},{y:.1}");
                    }
                }
                last = Some((x, y));
            }
            let _ = writeln!(
                s,
                r#"<path d="{d}" fill="none" stroke="{}" stroke-width="1.3"/>"#,
                se.color
            );
            let lx = LEFT + pw - 140.0 + 70.0 * k as f64 - 70.0 * (panel.series.len() as f64 - 1.0);
            let _ = writeln!(
                s,
                r#"<line x1="{lx}" x2="{}" y1="{}" y2="{}" stroke="{}" stroke-width="2"/><text x="{}" y="{}">{}</text>"#,
                lx + 18.0,
                y0 + 14.0,
                y0 + 14.0,
                se.color,
                lx + 22.0,
                y0 + 18.0,
                xml(se.label)
            );
        }
    }
    let _ = writeln!(
        s,
        r#"<text x="{}" y="{}" text-anchor="middle">time [s]</text>"#,
        LEFT + pw / 2.0,
        h - 8.0
    );
    s.push_str("</svg>\n");
    s
}

fn fmt_tick(v: f64) -> String {
    if v.abs() < 1e-9 {
        "0".into()
    } else if (v - v.round()).abs() < 1e-9 {
        format!("{v:.0}")
    } else {
        format!("{v:.2}").trim_end_matches('0').to_string()
    }
}

pub fn xml(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

pub fn panel<'a>(ylabel: &'a str, series: Vec<Series<'a>>) -> Panel<'a> {
    Panel {
        ylabel,
        series,
        yticks: None,
        log: false,
        hlines: vec![],
    }
}
