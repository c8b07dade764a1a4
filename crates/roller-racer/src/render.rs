//! A top-down RGB frame of one Roller Racer: both platforms, the wheels, the hinge, the
//! trace of P and the reward axis, on a 10 cm grid. A tiny rasteriser (convex polygons and
//! discs), so the kernel needs no graphics dependency.

use crate::batch::EnvState;
use crate::error::{check, Error, Result};
use crate::params::Params;

/// What part of the plane a frame shows.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct View {
    /// World x at the frame's centre (m).
    pub center_x: f64,
    /// World y at the frame's centre (m).
    pub center_y: f64,
    /// World width shown across the frame (m).
    pub width_m: f64,
}

/// Colours (RGB) of the frame's elements.
pub mod colors {
    /// Background.
    pub const BACKGROUND: [u8; 3] = [250, 250, 247];
    /// Grid lines every 10 cm.
    pub const GRID: [u8; 3] = [222, 222, 218];
    /// The reward axis through P.
    pub const AXIS: [u8; 3] = [235, 150, 150];
    /// The trace of P.
    pub const TRACE: [u8; 3] = [70, 130, 200];
    /// Platform 1 (the front platform, heading psi).
    pub const PLATFORM1: [u8; 3] = [40, 70, 140];
    /// Platform 2 (heading psi + phi).
    pub const PLATFORM2: [u8; 3] = [215, 120, 30];
    /// Wheels.
    pub const WHEEL: [u8; 3] = [20, 20, 20];
    /// The hinge P.
    pub const HINGE: [u8; 3] = [200, 30, 30];
}

struct Canvas<'a> {
    w: usize,
    h: usize,
    buf: &'a mut [u8],
    view: View,
    scale: f64,
}

type Pt = (f64, f64);

impl Canvas<'_> {
    fn px(&self, x: f64, y: f64) -> Pt {
        (
            self.w as f64 * 0.5 + (x - self.view.center_x) * self.scale,
            self.h as f64 * 0.5 - (y - self.view.center_y) * self.scale,
        )
    }

    fn put(&mut self, i: usize, j: usize, c: [u8; 3]) {
        let k = 3 * (j * self.w + i);
        self.buf[k..k + 3].copy_from_slice(&c);
    }

    fn bbox(&self, pts: &[Pt], pad: f64) -> Option<(usize, usize, usize, usize)> {
        let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
        for &(x, y) in pts {
            x0 = x0.min(x);
            y0 = y0.min(y);
            x1 = x1.max(x);
            y1 = y1.max(y);
        }
        let (x0, y0) = ((x0 - pad).floor().max(0.0), (y0 - pad).floor().max(0.0));
        let (x1, y1) = (
            (x1 + pad).ceil().min(self.w as f64 - 1.0),
            (y1 + pad).ceil().min(self.h as f64 - 1.0),
        );
        if !(x0 <= x1 && y0 <= y1) {
            return None;
        }
        Some((x0 as usize, y0 as usize, x1 as usize, y1 as usize))
    }

    /// Fills a convex polygon given in world coordinates.
    fn polygon(&mut self, world: &[Pt], c: [u8; 3]) {
        let mut pts = [(0.0, 0.0); 8];
        let n = world.len().min(8);
        for (k, &(x, y)) in world.iter().take(n).enumerate() {
            pts[k] = self.px(x, y);
        }
        let pts = &pts[..n];
        let Some((i0, j0, i1, j1)) = self.bbox(pts, 0.0) else {
            return;
        };
        // orientation-independent inside test
        let area: f64 = (0..n)
            .map(|k| {
                let (a, b) = (pts[k], pts[(k + 1) % n]);
                a.0 * b.1 - b.0 * a.1
            })
            .sum();
        let sgn = if area >= 0.0 { 1.0 } else { -1.0 };
        for j in j0..=j1 {
            for i in i0..=i1 {
                let (x, y) = (i as f64 + 0.5, j as f64 + 0.5);
                let inside = (0..n).all(|k| {
                    let (a, b) = (pts[k], pts[(k + 1) % n]);
                    sgn * ((b.0 - a.0) * (y - a.1) - (b.1 - a.1) * (x - a.0)) >= 0.0
                });
                if inside {
                    self.put(i, j, c);
                }
            }
        }
    }

    /// A segment of the given world width.
    fn segment(&mut self, a: Pt, b: Pt, width: f64, c: [u8; 3]) {
        let (dx, dy) = (b.0 - a.0, b.1 - a.1);
        let len = dx.hypot(dy);
        if len == 0.0 {
            return;
        }
        let (nx, ny) = (-dy / len * width * 0.5, dx / len * width * 0.5);
        self.polygon(
            &[
                (a.0 + nx, a.1 + ny),
                (b.0 + nx, b.1 + ny),
                (b.0 - nx, b.1 - ny),
                (a.0 - nx, a.1 - ny),
            ],
            c,
        );
    }

    /// A disc of world radius r.
    fn disc(&mut self, center: Pt, r: f64, c: [u8; 3]) {
        let (cx, cy) = self.px(center.0, center.1);
        let rp = (r * self.scale).max(1.0);
        let Some((i0, j0, i1, j1)) = self.bbox(&[(cx, cy)], rp) else {
            return;
        };
        for j in j0..=j1 {
            for i in i0..=i1 {
                let (x, y) = (i as f64 + 0.5 - cx, j as f64 + 0.5 - cy);
                if x * x + y * y <= rp * rp {
                    self.put(i, j, c);
                }
            }
        }
    }
}

/// The largest side of a frame (pixels).
pub const MAX_DIM: usize = 4096;

/// Bytes of an RGB frame of `width` x `height` pixels, each side in 1..=[`MAX_DIM`].
pub fn frame_len(width: usize, height: usize) -> Result<usize> {
    for (name, side) in [("width", width), ("height", height)] {
        check(
            (1..=MAX_DIM).contains(&side),
            name,
            side as f64,
            "must be in 1..=4096",
        )?;
    }
    Ok(width * height * 3)
}

/// The grid's spacing (m).
const GRID_M: f64 = 0.1;

/// The grid lines within `half` of `center`: one per multiple of [`GRID_M`], computed from
/// its index (no accumulated sum), at most one per 2 px of the frame.
fn grid_lines(center: f64, half: f64) -> impl Iterator<Item = f64> {
    let first = ((center - half) / GRID_M).floor();
    let last = ((center + half) / GRID_M).floor();
    let count = (last - first + 1.0).clamp(0.0, MAX_DIM as f64) as usize;
    (0..count).map(move |k| (first + k as f64) * GRID_M)
}

/// Draws env state `s` with parameters `p` into `out` (height * width * 3 bytes, RGB,
/// row-major from the top). `trace` holds past positions of P as [x, y] pairs.
pub fn render_frame(
    p: &Params,
    s: &EnvState,
    trace: &[[f64; 2]],
    view: View,
    width: usize,
    height: usize,
    out: &mut [u8],
) -> Result<()> {
    frame_len(width, height)?;
    check(
        view.width_m.is_finite() && view.width_m > 0.0,
        "view width",
        view.width_m,
        "must be finite and > 0",
    )?;
    check(
        view.center_x.is_finite() && view.center_y.is_finite(),
        "view centre",
        view.center_x + view.center_y,
        "must be finite",
    )?;
    if out.len() != width * height * 3 {
        return Err(Error::ShapeMismatch {
            what: "frame",
            got: out.len(),
            expected: width * height * 3,
        });
    }
    let mut cv = Canvas {
        w: width,
        h: height,
        buf: out,
        view,
        scale: width as f64 / view.width_m,
    };
    for px in cv.buf.chunks_exact_mut(3) {
        px.copy_from_slice(&colors::BACKGROUND);
    }
    // grid every 10 cm, where the lines are at least 2 px apart (a denser grid would be a
    // grey fill); each loop runs over a count, so a far-away or huge view cannot make it
    // spin (adding 0.1 to 1e17 leaves 1e17)
    let half_w = view.width_m * 0.5;
    let half_h = half_w * height as f64 / width as f64;
    let line = 1.0 / cv.scale;
    if GRID_M * cv.scale >= 2.0 {
        for gx in grid_lines(view.center_x, half_w) {
            let ends = ((gx, view.center_y - half_h), (gx, view.center_y + half_h));
            cv.segment(ends.0, ends.1, line, colors::GRID);
        }
        for gy in grid_lines(view.center_y, half_h) {
            let ends = ((view.center_x - half_w, gy), (view.center_x + half_w, gy));
            cv.segment(ends.0, ends.1, line, colors::GRID);
        }
    }
    // reward axis through P
    let reach = 2.0 * view.width_m;
    cv.segment(
        (s.x - reach * s.axis_x, s.y - reach * s.axis_y),
        (s.x + reach * s.axis_x, s.y + reach * s.axis_y),
        2.0 * line,
        colors::AXIS,
    );
    // trace of P
    for w in trace.windows(2) {
        cv.segment(
            (w[0][0], w[0][1]),
            (w[1][0], w[1][1]),
            2.0 * line,
            colors::TRACE,
        );
    }
    // platforms: bars from the hinge to just past each wheel pair
    let (e1x, e1y) = (s.psi.cos(), s.psi.sin());
    let (f1x, f1y) = ((s.psi + s.phi).cos(), (s.psi + s.phi).sin());
    let pt = (s.x, s.y);
    let c1 = (s.x + p.c1 * e1x, s.y + p.c1 * e1y);
    let c2 = (s.x - p.c2 * f1x, s.y - p.c2 * f1y);
    let bar = 0.35 * p.b1.min(p.b2);
    let tip1 = (s.x + (p.c1 + bar) * e1x, s.y + (p.c1 + bar) * e1y);
    let tip2 = (s.x - (p.c2 + bar) * f1x, s.y - (p.c2 + bar) * f1y);
    cv.segment(pt, tip1, bar, colors::PLATFORM1);
    cv.segment(pt, tip2, 0.8 * bar, colors::PLATFORM2);
    // axles and wheels
    let wheel_len = 0.6 * p.b1.max(p.b2);
    let wheel_w = 0.3 * bar;
    for (c, (tx, ty), b) in [(c1, (e1x, e1y), p.b1), (c2, (f1x, f1y), p.b2)] {
        let (nx, ny) = (-ty, tx);
        cv.segment(
            (c.0 - b * nx, c.1 - b * ny),
            (c.0 + b * nx, c.1 + b * ny),
            0.5 * wheel_w,
            colors::WHEEL,
        );
        for side in [-1.0, 1.0] {
            let w = (c.0 + side * b * nx, c.1 + side * b * ny);
            let h = 0.5 * wheel_len;
            cv.segment(
                (w.0 - h * tx, w.1 - h * ty),
                (w.0 + h * tx, w.1 + h * ty),
                wheel_w * 1.5,
                colors::WHEEL,
            );
        }
    }
    cv.disc(pt, 0.6 * bar, colors::HINGE);
    Ok(())
}
