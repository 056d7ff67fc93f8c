//! The drawing surface shared by every plot: one figure is drawn twice, on plotters' SVG backend
//! (`NAME.svg`, vector, text left to the viewer) and on its bitmap backend encoded with the `png`
//! crate (`NAME.png`), both through one enum backend ([`Canvas`]) so the drawing code is compiled
//! once. Text in the PNG is rasterised by plotters' pure-Rust `ab_glyph` path from
//! the bundled DejaVu Sans (`analysis/assets/`), so no system font library is needed. Also here:
//! the palette, a manual legend panel, NaN-aware polylines and error bars.

use std::path::{Path, PathBuf};
use std::sync::Once;

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters_backend::{BackendColor, BackendCoord, DrawingErrorKind};

use crate::AnalysisError;

/// DejaVu Sans (Bitstream Vera licence, see `assets/DejaVuSans-LICENSE.txt`).
static FONT: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");

/// A drawing error of plotters, as text (its error types are generic over the backend).
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct DrawError(pub String);

impl<E: std::error::Error + Send + Sync> From<DrawingAreaErrorKind<E>> for DrawError {
    fn from(e: DrawingAreaErrorKind<E>) -> Self {
        DrawError(e.to_string())
    }
}

/// The result of drawing a figure.
pub type DrawResult = Result<(), DrawError>;

/// A figure: its pixel size and how to draw it on a [`Canvas`].
pub trait Figure {
    /// Width and height \[px\].
    fn size(&self) -> (u32, u32);
    /// Draws on `root` (already white).
    fn draw(&self, root: &Area) -> DrawResult;
}

/// The SVG or the bitmap backend behind one type: every figure's drawing code is
/// monomorphised once instead of once per backend (half the compile time of this module).
pub enum Canvas<'a> {
    /// plotters' SVG backend (into a string).
    Svg(SVGBackend<'a>),
    /// plotters' RGB bitmap backend (into a buffer).
    Bitmap(BitMapBackend<'a>),
}

/// A drawing area of a [`Canvas`].
pub type Area<'a> = DrawingArea<Canvas<'a>, Shift>;

/// A backend error, as text.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct CanvasError(String);

fn conv<E: std::error::Error + Send + Sync>(
    e: DrawingErrorKind<E>,
) -> DrawingErrorKind<CanvasError> {
    match e {
        DrawingErrorKind::DrawingError(e) => {
            DrawingErrorKind::DrawingError(CanvasError(e.to_string()))
        }
        DrawingErrorKind::FontError(f) => DrawingErrorKind::FontError(f),
    }
}

macro_rules! forward {
    ($self:ident, $b:ident => $e:expr) => {
        match $self {
            Canvas::Svg($b) => $e.map_err(conv),
            Canvas::Bitmap($b) => $e.map_err(conv),
        }
    };
}

type CanvasResult<T = ()> = Result<T, DrawingErrorKind<CanvasError>>;

impl DrawingBackend for Canvas<'_> {
    type ErrorType = CanvasError;

    fn get_size(&self) -> (u32, u32) {
        match self {
            Canvas::Svg(b) => b.get_size(),
            Canvas::Bitmap(b) => b.get_size(),
        }
    }

    fn ensure_prepared(&mut self) -> CanvasResult {
        forward!(self, b => b.ensure_prepared())
    }

    fn present(&mut self) -> CanvasResult {
        forward!(self, b => b.present())
    }

    fn draw_pixel(&mut self, point: BackendCoord, color: BackendColor) -> CanvasResult {
        forward!(self, b => b.draw_pixel(point, color))
    }

    fn draw_line<S: plotters_backend::BackendStyle>(
        &mut self,
        from: BackendCoord,
        to: BackendCoord,
        style: &S,
    ) -> CanvasResult {
        forward!(self, b => b.draw_line(from, to, style))
    }

    fn draw_rect<S: plotters_backend::BackendStyle>(
        &mut self,
        upper_left: BackendCoord,
        bottom_right: BackendCoord,
        style: &S,
        fill: bool,
    ) -> CanvasResult {
        forward!(self, b => b.draw_rect(upper_left, bottom_right, style, fill))
    }

    fn draw_path<S: plotters_backend::BackendStyle, I: IntoIterator<Item = BackendCoord>>(
        &mut self,
        path: I,
        style: &S,
    ) -> CanvasResult {
        forward!(self, b => b.draw_path(path, style))
    }

    fn draw_circle<S: plotters_backend::BackendStyle>(
        &mut self,
        center: BackendCoord,
        radius: u32,
        style: &S,
        fill: bool,
    ) -> CanvasResult {
        forward!(self, b => b.draw_circle(center, radius, style, fill))
    }

    fn fill_polygon<S: plotters_backend::BackendStyle, I: IntoIterator<Item = BackendCoord>>(
        &mut self,
        vert: I,
        style: &S,
    ) -> CanvasResult {
        forward!(self, b => b.fill_polygon(vert, style))
    }

    fn draw_text<TStyle: plotters_backend::BackendTextStyle>(
        &mut self,
        text: &str,
        style: &TStyle,
        pos: BackendCoord,
    ) -> CanvasResult {
        forward!(self, b => b.draw_text(text, style, pos))
    }

    fn estimate_text_size<TStyle: plotters_backend::BackendTextStyle>(
        &self,
        text: &str,
        style: &TStyle,
    ) -> CanvasResult<(u32, u32)> {
        forward!(self, b => b.estimate_text_size(text, style))
    }

    fn blit_bitmap(&mut self, pos: BackendCoord, size: (u32, u32), src: &[u8]) -> CanvasResult {
        forward!(self, b => b.blit_bitmap(pos, size, src))
    }
}

fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The bundled font is valid; a failure would only leave text undrawn.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

/// Draws `fig` into `out/NAME.svg` and `out/NAME.png`; returns both paths (PNG first).
pub fn save(fig: &impl Figure, out: &Path, name: &str) -> Result<Vec<PathBuf>, AnalysisError> {
    register_font();
    let (w, h) = fig.size();
    let plot_err = |path: &Path, e: DrawError| AnalysisError::Plot {
        path: path.to_owned(),
        message: e.0,
    };
    let svg_path = out.join(format!("{name}.svg"));
    let png_path = out.join(format!("{name}.png"));

    let mut svg = String::new();
    {
        let root = Canvas::Svg(SVGBackend::with_string(&mut svg, (w, h))).into_drawing_area();
        root.fill(&WHITE)
            .map_err(|e| plot_err(&svg_path, e.into()))?;
        fig.draw(&root).map_err(|e| plot_err(&svg_path, e))?;
        root.present().map_err(|e| plot_err(&svg_path, e.into()))?;
    }
    write_file(&svg_path, svg.as_bytes())?;

    let mut buf = vec![255u8; (w as usize) * (h as usize) * 3];
    {
        let root = Canvas::Bitmap(BitMapBackend::with_buffer(&mut buf, (w, h))).into_drawing_area();
        fig.draw(&root).map_err(|e| plot_err(&png_path, e))?;
        root.present().map_err(|e| plot_err(&png_path, e.into()))?;
    }
    let png = encode_png(&buf, w, h).map_err(|message| AnalysisError::Plot {
        path: png_path.clone(),
        message,
    })?;
    write_file(&png_path, &png)?;
    Ok(vec![png_path, svg_path])
}

fn write_file(path: &Path, bytes: &[u8]) -> Result<(), AnalysisError> {
    std::fs::write(path, bytes).map_err(|source| AnalysisError::Io {
        path: path.to_owned(),
        source,
    })
}

/// An 8-bit RGB buffer as PNG bytes.
pub fn encode_png(rgb: &[u8], w: u32, h: u32) -> Result<Vec<u8>, String> {
    let mut out = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut out, w, h);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        enc.set_compression(png::Compression::Balanced);
        let mut wr = enc.write_header().map_err(|e| e.to_string())?;
        wr.write_image_data(rgb).map_err(|e| e.to_string())?;
        wr.finish().map_err(|e| e.to_string())?;
    }
    Ok(out)
}

/// Distinct line colours (Tableau 10), cycled by index.
pub fn colour(i: usize) -> RGBColor {
    const P: [RGBColor; 10] = [
        RGBColor(31, 119, 180),
        RGBColor(255, 127, 14),
        RGBColor(44, 160, 44),
        RGBColor(214, 39, 40),
        RGBColor(148, 103, 189),
        RGBColor(140, 86, 75),
        RGBColor(227, 119, 194),
        RGBColor(127, 127, 127),
        RGBColor(188, 189, 34),
        RGBColor(23, 190, 207),
    ];
    P[i % P.len()]
}

/// The colour of a steering mode, fixed so every figure agrees.
pub fn steering_colour(mode: &str) -> RGBColor {
    match mode {
        "leader_follower" => RGBColor(214, 39, 40),
        "virtual_structure" => RGBColor(31, 119, 180),
        _ => RGBColor(127, 127, 127),
    }
}

/// Text style of the given size in the bundled font.
pub fn font(size: f64) -> TextStyle<'static> {
    ("sans-serif", size).into_font().color(&BLACK)
}

/// How a legend entry is drawn.
#[derive(Clone, Copy, Debug)]
pub enum Mark {
    /// A solid line.
    Line(RGBColor, u32),
    /// A dashed line.
    Dashed(RGBColor, u32),
    /// A filled square.
    Patch(RGBColor),
    /// A hollow triangle (a UAV marker).
    Triangle(RGBColor),
    /// A cross.
    Cross(RGBColor),
    /// No sample: a line of text.
    Text,
}

/// Draws legend entries top-down in `area` (a strip beside the chart).
pub fn legend(area: &Area, title: &str, entries: &[(String, Mark)]) -> DrawResult {
    let x0 = 8;
    let mut y = 40;
    if !title.is_empty() {
        area.draw(&Text::new(title.to_string(), (x0, y - 4), font(15.0)))?;
        y += 22;
    }
    for (label, m) in entries {
        let (a, b) = ((x0, y + 7), (x0 + 28, y + 7));
        match *m {
            Mark::Text => {}
            Mark::Line(c, w) => {
                area.draw(&PathElement::new(vec![a, b], c.stroke_width(w)))?;
            }
            Mark::Dashed(c, w) => {
                for k in 0..3 {
                    let xs = x0 + 11 * k;
                    area.draw(&PathElement::new(
                        vec![(xs, y + 7), (xs + 6, y + 7)],
                        c.stroke_width(w),
                    ))?;
                }
            }
            Mark::Patch(c) => {
                area.draw(&Rectangle::new(
                    [(x0 + 4, y + 1), (x0 + 24, y + 13)],
                    c.filled(),
                ))?;
            }
            Mark::Triangle(c) => {
                area.draw(&Polygon::new(
                    vec![(x0 + 24, y + 7), (x0 + 6, y), (x0 + 6, y + 14)],
                    c.filled(),
                ))?;
            }
            Mark::Cross(c) => {
                area.draw(&PathElement::new(
                    vec![(x0 + 8, y + 1), (x0 + 20, y + 13)],
                    c.stroke_width(2),
                ))?;
                area.draw(&PathElement::new(
                    vec![(x0 + 8, y + 13), (x0 + 20, y + 1)],
                    c.stroke_width(2),
                ))?;
            }
        }
        area.draw(&Text::new(label.clone(), (x0 + 36, y), font(14.0)))?;
        y += 22;
    }
    Ok(())
}

/// Splits a polyline into its finite runs, also breaking where y jumps by more than `jump`
/// (angles that wrap): NaN gaps and wraps are not drawn as lines.
pub fn finite_runs(points: &[(f64, f64)], jump: f64) -> Vec<Vec<(f64, f64)>> {
    let mut out: Vec<Vec<(f64, f64)>> = Vec::new();
    let mut cur: Vec<(f64, f64)> = Vec::new();
    for &(x, y) in points {
        if !(x.is_finite() && y.is_finite()) {
            if !cur.is_empty() {
                out.push(std::mem::take(&mut cur));
            }
            continue;
        }
        if let Some(&(_, py)) = cur.last()
            && (y - py).abs() > jump
        {
            out.push(std::mem::take(&mut cur));
        }
        cur.push((x, y));
    }
    if !cur.is_empty() {
        out.push(cur);
    }
    out
}

/// (min, max) of the finite values, padded by `pad` of the span (or ±1 when flat or empty).
pub fn padded_range(values: impl IntoIterator<Item = f64>, pad: f64) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.into_iter().filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    let span = hi - lo;
    if span < 1e-9 {
        return (lo - 1.0, hi + 1.0);
    }
    (lo - pad * span, hi + pad * span)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn runs_split_at_nan_and_wraps() {
        let p = [
            (0.0, 1.0),
            (1.0, 2.0),
            (2.0, f64::NAN),
            (3.0, 179.0),
            (4.0, -179.0),
        ];
        let r = finite_runs(&p, 180.0);
        assert_eq!(r.len(), 3);
        assert_eq!(r[0].len(), 2);
    }

    #[test]
    fn png_signature() {
        let b = encode_png(&[0u8; 12], 2, 2).unwrap();
        assert_eq!(&b[..8], b"\x89PNG\r\n\x1a\n");
    }
}
