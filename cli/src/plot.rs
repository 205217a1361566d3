//! SVG figures in the style of seed 002 Fig. 6: φ1, φ2 and the logic mode q against time.
//! Written directly as SVG (no font or image dependencies; opens in any browser).

mod svg;

use pendubot_core::sim::Sample;
use std::fmt::Write;
use svg::{decimate, panel, render, xml, Series};

/// A run as the figures need it (from a simulation, a CSV, or a bag).
#[derive(Debug, Clone, Default)]
pub struct Trace {
    pub t: Vec<f64>,
    pub x: Vec<[f64; 4]>,
    pub u: Vec<f64>,
    pub q: Vec<i8>,
    /// Energies the supervisor saw: W_u, W_r, W_ur, W_ru.
    pub w: Vec<[f64; 4]>,
}

impl Trace {
    pub fn from_samples(samples: &[Sample]) -> Self {
        let mut tr = Trace::default();
        for s in samples {
            tr.t.push(s.t);
            tr.x.push(s.x);
            tr.u.push(s.u);
            tr.q.push(s.q);
            let e = &s.energies;
            tr.w.push([e.w_u, e.w_r, e.w_ur, e.w_ru]);
        }
        tr
    }
    fn t_end(&self) -> f64 {
        self.t.last().copied().unwrap_or(1.0)
    }
    fn col(&self, f: impl Fn(usize) -> f64) -> Vec<(f64, f64)> {
        decimate((0..self.t.len()).map(|k| (self.t[k], f(k))).collect(), 3000)
    }
}

/// Seed 002 Fig. 6 style: φ1, φ2, u and the logic mode q against time; jumps dashed.
pub fn angles_figure(title: &str, tr: &Trace, jump_times: &[f64]) -> String {
    let s = |label, color, points, step| Series {
        label,
        color,
        points,
        step,
    };
    let mut q = panel(
        "logic mode q",
        vec![s("q", "#c0392b", tr.col(|k| tr.q[k] as f64), true)],
    );
    q.yticks = Some(vec![-3.0, -2.0, 0.0, 1.0, 2.0, 4.0]);
    let panels = vec![
        panel(
            "φ1 [rad]",
            vec![s("φ1", "#1f5fbf", tr.col(|k| tr.x[k][0]), false)],
        ),
        panel(
            "φ2 [rad]",
            vec![s("φ2", "#2a9d3a", tr.col(|k| tr.x[k][2]), false)],
        ),
        panel("u [N·m]", vec![s("u", "#888", tr.col(|k| tr.u[k]), false)]),
        q,
    ];
    let marks: Vec<(f64, String)> = jump_times.iter().map(|t| (*t, String::new())).collect();
    render(title, tr.t_end(), panels, &marks)
}

/// Seed 002 Fig. 9/10 style: the energies the supervisor thresholds, on a log scale, with the
/// thresholds drawn.
pub fn energy_figure(
    title: &str,
    tr: &Trace,
    th: Option<&pendubot_core::supervisor::Thresholds>,
    jump_times: &[f64],
) -> String {
    let lg = |v: f64| v.max(1e-6).log10();
    let s = |label, color, points| Series {
        label,
        color,
        points,
        step: false,
    };
    let mut p1 = panel(
        "W_u, W_r [J]",
        vec![
            s("W_u", "#c0392b", tr.col(|k| lg(tr.w[k][0]))),
            s("W_r", "#1f5fbf", tr.col(|k| lg(tr.w[k][1]))),
        ],
    );
    let mut p2 = panel(
        "W_ur, W_ru [J]",
        vec![
            s("W_ur", "#8e44ad", tr.col(|k| lg(tr.w[k][2]))),
            s("W_ru", "#d68910", tr.col(|k| lg(tr.w[k][3]))),
        ],
    );
    for p in [&mut p1, &mut p2] {
        p.log = true;
        p.yticks = Some((-6..=1).map(|e| e as f64).collect());
    }
    if let Some(th) = th {
        p1.hlines = vec![
            (lg(th.c_u), format!("c_u = {}", th.c_u)),
            (lg(th.c_u_exit), format!("c̄_u = {}", th.c_u_exit)),
            (lg(th.c_r), format!("c_r = {}", th.c_r)),
            (lg(th.c_r_exit), format!("c̄_r = {}", th.c_r_exit)),
            (lg(th.c_r_to_u), format!("c_r→u = {}", th.c_r_to_u)),
        ];
        p2.hlines = vec![(
            lg(th.c_ur_to_r),
            format!("c_ur→r = c_ru→r = {}", th.c_ur_to_r),
        )];
    }
    let mut q = panel(
        "logic mode q",
        vec![Series {
            label: "q",
            color: "#444",
            points: tr.col(|k| tr.q[k] as f64),
            step: true,
        }],
    );
    q.yticks = Some(vec![-3.0, -2.0, 0.0, 1.0, 2.0, 4.0]);
    let marks: Vec<(f64, String)> = jump_times.iter().map(|t| (*t, String::new())).collect();
    render(title, tr.t_end(), vec![p1, p2, q], &marks)
}

/// Colour of a logic mode in the phase-plane figure.
fn mode_color(q: i8) -> &'static str {
    match q {
        -3 => "#c0392b",
        -2 => "#1f5fbf",
        0 => "#7f8c8d",
        1 => "#8e44ad",
        2 => "#e67e22",
        _ => "#16a085",
    }
}

/// Seed 002 Fig. 7/8 style: the path in the (φ1, φ2) plane (angles wrapped to (−π, π]),
/// coloured by logic mode, with the four equilibria marked.
pub fn phase_figure(title: &str, tr: &Trace) -> String {
    use pendubot_core::model::wrap_pi;
    use std::f64::consts::PI;
    let size = 640.0;
    let m = 60.0;
    let sc = |a: f64| m + (a + PI) / (2.0 * PI) * (size - 2.0 * m);
    let sx = sc;
    let sy = |a: f64| size - sc(a);
    let mut out = String::new();
    let _ = writeln!(
        out,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{size}" height="{}" viewBox="0 0 {size} {}" font-family="sans-serif" font-size="12">"#,
        size + 40.0,
        size + 40.0
    );
    let _ = writeln!(
        out,
        r##"<rect width="100%" height="100%" fill="white"/><text x="{}" y="22" font-size="15" text-anchor="middle">{}</text>"##,
        size / 2.0,
        xml(title)
    );
    let _ = writeln!(
        out,
        r##"<rect x="{m}" y="{m}" width="{}" height="{}" fill="none" stroke="#444"/>"##,
        size - 2.0 * m,
        size - 2.0 * m
    );
    for (v, label) in [
        (-PI, "−π"),
        (-PI / 2.0, "−π/2"),
        (0.0, "0"),
        (PI / 2.0, "π/2"),
        (PI, "π"),
    ] {
        let _ = writeln!(
            out,
            r##"<line x1="{0:.1}" x2="{0:.1}" y1="{m}" y2="{1}" stroke="#eee"/><text x="{0:.1}" y="{2}" text-anchor="middle">{3}</text>"##,
            sx(v),
            size - m,
            size - m + 16.0,
            label
        );
        let _ = writeln!(
            out,
            r##"<line y1="{0:.1}" y2="{0:.1}" x1="{m}" x2="{1}" stroke="#eee"/><text y="{2:.1}" x="{3}" text-anchor="end">{4}</text>"##,
            sy(v),
            size - m,
            sy(v) + 4.0,
            m - 6.0,
            label
        );
    }
    let _ = writeln!(
        out,
        r#"<text x="{}" y="{}" text-anchor="middle">φ1 [rad]</text><text x="16" y="{}" transform="rotate(-90 16 {})" text-anchor="middle">φ2 [rad]</text>"#,
        size / 2.0,
        size - m + 34.0,
        size / 2.0,
        size / 2.0
    );
    // Path segments of one mode, broken where an angle wraps.
    let step = (tr.t.len() / 20000).max(1);
    let mut k = 0;
    while k + step < tr.t.len() {
        let q = tr.q[k];
        let mut d = String::new();
        let (mut px, mut py) = (wrap_pi(tr.x[k][0]), wrap_pi(tr.x[k][2]));
        let _ = write!(d, "M{:.1},{:.1}", sx(px), sy(py));
        let mut j = k + step;
        while j < tr.t.len() && tr.q[j] == q {
            let (x, y) = (wrap_pi(tr.x[j][0]), wrap_pi(tr.x[j][2]));
            if (x - px).abs() > PI || (y - py).abs() > PI {
                let _ = write!(d, "M{:.1},{:.1}", sx(x), sy(y));
            } else {
                let _ = write!(d, "L{:.1},{:.1}", sx(x), sy(y));
            }
            (px, py) = (x, y);
            j += step;
        }
        let _ = writeln!(
            out,
            r#"<path d="{d}" fill="none" stroke="{}" stroke-width="1" stroke-opacity="0.8"/>"#,
            mode_color(q)
        );
        k = j.max(k + step);
    }
    for (x, y, label) in [
        (0.0, 0.0, "A_u"),
        (PI, 0.0, "A_r"),
        (-PI, 0.0, "A_r"),
        (0.0, PI, "A_ur"),
        (0.0, -PI, "A_ur"),
        (PI, PI, "A_ru"),
        (-PI, -PI, "A_ru"),
        (PI, -PI, "A_ru"),
        (-PI, PI, "A_ru"),
    ] {
        let _ = writeln!(
            out,
            r##"<circle cx="{:.1}" cy="{:.1}" r="5" fill="none" stroke="black" stroke-width="1.5"/><text x="{:.1}" y="{:.1}" font-size="11">{label}</text>"##,
            sx(x),
            sy(y),
            sx(x) + 7.0,
            sy(y) - 7.0
        );
    }
    if let (Some(x0), Some(_)) = (tr.x.first(), tr.x.last()) {
        let _ = writeln!(
            out,
            r##"<circle cx="{:.1}" cy="{:.1}" r="4" fill="black"/><text x="{:.1}" y="{:.1}" font-size="11">start</text>"##,
            sx(wrap_pi(x0[0])),
            sy(wrap_pi(x0[2])),
            sx(wrap_pi(x0[0])) + 6.0,
            sy(wrap_pi(x0[2])) + 14.0
        );
    }
    for (i, (q, name)) in [
        (-3, "q=-3 catch upright"),
        (-2, "q=-2 catch rest"),
        (0, "q=0 recovery"),
        (1, "q=1 throw down"),
        (2, "q=2 throw up"),
        (4, "q=4 reset"),
    ]
    .iter()
    .enumerate()
    {
        let y = m + 14.0 + 14.0 * i as f64;
        let _ = writeln!(
            out,
            r#"<line x1="{}" x2="{}" y1="{y}" y2="{y}" stroke="{}" stroke-width="3"/><text x="{}" y="{}" font-size="10">{name}</text>"#,
            size - m - 130.0,
            size - m - 112.0,
            mode_color(*q),
            size - m - 108.0,
            y + 3.0
        );
    }
    out.push_str("</svg>\n");
    out
}

/// Reads a trajectory CSV written by `pendubot sim`.
pub fn trace_from_csv(path: &std::path::Path) -> anyhow::Result<Trace> {
    use anyhow::anyhow;
    let text = pendubot_nodes::files::read(path)?;
    let mut lines = text.lines();
    let header: Vec<&str> = lines
        .next()
        .ok_or_else(|| anyhow!("{}: empty", path.display()))?
        .split(',')
        .collect();
    let col = |name: &str| {
        header
            .iter()
            .position(|h| *h == name)
            .ok_or_else(|| anyhow!("{}: no column {name}", path.display()))
    };
    let (ct, c1, c2, c3, c4, cu, cq) = (
        col("t")?,
        col("phi1")?,
        col("dphi1")?,
        col("phi2")?,
        col("dphi2")?,
        col("u")?,
        col("q")?,
    );
    let cw = [col("w_u")?, col("w_r")?, col("w_ur")?, col("w_ru")?];
    let mut tr = Trace::default();
    for (i, line) in lines.enumerate() {
        let f: Vec<&str> = line.split(',').collect();
        let num = |c: usize| -> anyhow::Result<f64> {
            f.get(c).and_then(|v| v.parse::<f64>().ok()).ok_or_else(|| {
                anyhow!(
                    "{}: line {}: column {} is not a number",
                    path.display(),
                    i + 2,
                    header[c]
                )
            })
        };
        tr.t.push(num(ct)?);
        tr.x.push([num(c1)?, num(c2)?, num(c3)?, num(c4)?]);
        tr.u.push(num(cu)?);
        tr.q.push(num(cq)? as i8);
        tr.w.push([num(cw[0])?, num(cw[1])?, num(cw[2])?, num(cw[3])?]);
    }
    Ok(tr)
}

/// Times at which q changed.
pub fn mode_changes(tr: &Trace) -> Vec<f64> {
    (1..tr.q.len())
        .filter(|&k| tr.q[k] != tr.q[k - 1])
        .map(|k| tr.t[k])
        .collect()
}

/// Writes the three figures of a run into `dir`; returns their paths.
pub fn write_figures(
    dir: &std::path::Path,
    name: &str,
    tr: &Trace,
    th: Option<&pendubot_core::supervisor::Thresholds>,
    title_suffix: &str,
) -> anyhow::Result<Vec<std::path::PathBuf>> {
    use anyhow::Context;
    let jumps = mode_changes(tr);
    let figures = [
        (
            "plot.svg",
            angles_figure(&format!("{name}{title_suffix}"), tr, &jumps),
        ),
        (
            "phase.svg",
            phase_figure(&format!("{name}: path in the (φ1, φ2) plane by mode"), tr),
        ),
        (
            "energies.svg",
            energy_figure(&format!("{name}: energies and thresholds"), tr, th, &jumps),
        ),
    ];
    let mut out = Vec::new();
    for (file, svg) in figures {
        let p = dir.join(file);
        std::fs::write(&p, svg).with_context(|| format!("cannot write {}", p.display()))?;
        out.push(p);
    }
    Ok(out)
}
