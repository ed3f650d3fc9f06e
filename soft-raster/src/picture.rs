//! Pictures of meshes (filled faces and wireframe, optionally over a grey image) as RGBA
//! buffers and PNG files, drawn with tiny-skia.

use crate::error::RasterError;
use crate::{Face, Point, validate_mesh};
use tiny_skia::{Color, FillRule, Paint, PathBuilder, Pixmap, Stroke, Transform};

/// A plain RGBA8 picture (not premultiplied), row-major.
///
/// ```
/// use soft_raster::Rgba;
/// let pic = Rgba::from_grey(&[0.0, 1.0], 2, 1, 1);
/// assert_eq!((pic.width, pic.height), (2, 1));
/// assert_eq!(&pic.data[4..8], &[255, 255, 255, 255]);
/// ```
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Rgba {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// `width × height × 4` bytes.
    pub data: Vec<u8>,
}

impl Rgba {
    /// Encodes the picture as PNG.
    ///
    /// ```
    /// use soft_raster::Rgba;
    /// let png = Rgba::from_grey(&[0.5; 4], 2, 2, 3).to_png()?;
    /// assert_eq!(&png[1..4], b"PNG");
    /// # Ok::<(), soft_raster::RasterError>(())
    /// ```
    pub fn to_png(&self) -> Result<Vec<u8>, RasterError> {
        let pm = self.pixmap()?;
        pm.encode_png()
            .map_err(|e| RasterError::Picture(e.to_string()))
    }

    fn pixmap(&self) -> Result<Pixmap, RasterError> {
        let mut pm = Pixmap::new(self.width, self.height)
            .ok_or_else(|| RasterError::Picture("empty picture".into()))?;
        if self.data.len() != pm.data().len() {
            return Err(RasterError::LengthMismatch {
                what: "rgba data",
                expected: pm.data().len(),
                got: self.data.len(),
            });
        }
        for (dst, src) in pm.pixels_mut().iter_mut().zip(self.data.chunks_exact(4)) {
            *dst = tiny_skia::ColorU8::from_rgba(src[0], src[1], src[2], src[3]).premultiply();
        }
        Ok(pm)
    }

    fn from_pixmap(pm: &Pixmap) -> Rgba {
        let mut data = Vec::with_capacity(pm.data().len());
        for p in pm.pixels() {
            let c = p.demultiply();
            data.extend_from_slice(&[c.red(), c.green(), c.blue(), c.alpha()]);
        }
        Rgba {
            width: pm.width(),
            height: pm.height(),
            data,
        }
    }

    /// A grey picture of a row-major image with values in [0, 1] (0 black), scaled by
    /// nearest neighbour to `scale` pixels per image pixel.
    ///
    /// ```
    /// use soft_raster::Rgba;
    /// let pic = Rgba::from_grey(&[0.0, 1.0, 1.0, 0.0], 2, 2, 4);
    /// assert_eq!((pic.width, pic.height, pic.data.len()), (8, 8, 8 * 8 * 4));
    /// assert_eq!(pic.data[0], 0); // black top-left
    /// ```
    pub fn from_grey(pixels: &[f64], width: usize, height: usize, scale: u32) -> Rgba {
        let (w, h) = (width as u32 * scale, height as u32 * scale);
        let mut data = Vec::with_capacity((w * h * 4) as usize);
        for y in 0..h {
            for x in 0..w {
                let i = (y / scale) as usize * width + (x / scale) as usize;
                let v =
                    (pixels.get(i).copied().unwrap_or(0.0).clamp(0.0, 1.0) * 255.0).round() as u8;
                data.extend_from_slice(&[v, v, v, 255]);
            }
        }
        Rgba {
            width: w,
            height: h,
            data,
        }
    }
}

/// Colours and sizes of a mesh picture. Start from [`Style::DEFAULT`] and change fields
/// with the `with_*` setters.
///
/// ```
/// use soft_raster::Style;
/// let s = Style::DEFAULT.with_fill([0, 128, 255, 200]).with_hidden_edge(None);
/// assert_eq!(s.fill, [0, 128, 255, 200]);
/// assert_eq!(s.hidden_edge, None);
/// assert_eq!(s.line_width, Style::DEFAULT.line_width);
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub struct Style {
    /// Fill of visible faces (RGBA).
    pub fill: [u8; 4],
    /// Wireframe of visible faces.
    pub edge: [u8; 4],
    /// Wireframe of hidden faces; `None` does not draw them.
    pub hidden_edge: Option<[u8; 4]>,
    /// Line width in picture pixels.
    pub line_width: f32,
}

impl Style {
    /// Translucent orange faces, yellow edges, faint blue hidden edges, 1-pixel lines.
    ///
    /// ```
    /// use soft_raster::Style;
    /// assert_eq!(Style::DEFAULT.line_width, 1.0);
    /// ```
    pub const DEFAULT: Style = Style {
        fill: [230, 90, 40, 150],
        edge: [255, 230, 80, 255],
        hidden_edge: Some([90, 140, 255, 110]),
        line_width: 1.0,
    };

    /// With another face fill.
    ///
    /// ```
    /// use soft_raster::Style;
    /// assert_eq!(Style::DEFAULT.with_fill([1, 2, 3, 4]).fill, [1, 2, 3, 4]);
    /// ```
    pub fn with_fill(mut self, rgba: [u8; 4]) -> Self {
        self.fill = rgba;
        self
    }

    /// With another edge colour.
    ///
    /// ```
    /// use soft_raster::Style;
    /// assert_eq!(Style::DEFAULT.with_edge([0, 0, 0, 255]).edge, [0, 0, 0, 255]);
    /// ```
    pub fn with_edge(mut self, rgba: [u8; 4]) -> Self {
        self.edge = rgba;
        self
    }

    /// With another hidden-edge colour (`None`: hidden faces are not drawn).
    ///
    /// ```
    /// use soft_raster::Style;
    /// assert_eq!(Style::DEFAULT.with_hidden_edge(None).hidden_edge, None);
    /// ```
    pub fn with_hidden_edge(mut self, rgba: Option<[u8; 4]>) -> Self {
        self.hidden_edge = rgba;
        self
    }

    /// With another line width in picture pixels.
    ///
    /// ```
    /// use soft_raster::Style;
    /// assert_eq!(Style::DEFAULT.with_line_width(2.5).line_width, 2.5);
    /// ```
    pub fn with_line_width(mut self, width: f32) -> Self {
        self.line_width = width;
        self
    }
}

impl Default for Style {
    fn default() -> Self {
        Style::DEFAULT
    }
}

fn paint(c: [u8; 4]) -> Paint<'static> {
    let mut p = Paint::default();
    p.set_color(Color::from_rgba8(c[0], c[1], c[2], c[3]));
    p.anti_alias = true;
    p
}

/// Draws a mesh over `base` (a background picture whose extent is the NDC square
/// [-1, 1]², x right, y down). `visible = None` draws every face as visible.
///
/// ```
/// use soft_raster::{Rgba, Style, draw_mesh};
/// let base = Rgba::from_grey(&[0.0; 16], 4, 4, 8);
/// let v = [[-0.8, -0.8], [0.8, -0.8], [0.0, 0.8]];
/// let pic = draw_mesh(&base, &v, &[[0, 1, 2]], None, &Style::DEFAULT)?;
/// assert_eq!((pic.width, pic.height), (32, 32));
/// assert_ne!(pic.data, base.data); // the face was drawn
/// assert!(draw_mesh(&base, &v, &[[0, 1, 5]], None, &Style::DEFAULT).is_err());
/// # Ok::<(), soft_raster::RasterError>(())
/// ```
pub fn draw_mesh(
    base: &Rgba,
    vertices: &[Point],
    faces: &[Face],
    visible: Option<&[bool]>,
    style: &Style,
) -> Result<Rgba, RasterError> {
    validate_mesh(vertices, faces)?;
    if let Some(v) = visible
        && v.len() != faces.len()
    {
        return Err(RasterError::LengthMismatch {
            what: "visible",
            expected: faces.len(),
            got: v.len(),
        });
    }
    let mut pm = base.pixmap()?;
    let (sx, sy) = (pm.width() as f32 / 2.0, pm.height() as f32 / 2.0);
    let to_px = |p: Point| ((p[0] as f32 + 1.0) * sx, (p[1] as f32 + 1.0) * sy);
    let stroke = Stroke {
        width: style.line_width,
        ..Stroke::default()
    };
    let path_of = |f: &Face| {
        let mut pb = PathBuilder::new();
        let (x, y) = to_px(vertices[f[0] as usize]);
        pb.move_to(x, y);
        for &i in &f[1..] {
            let (x, y) = to_px(vertices[i as usize]);
            pb.line_to(x, y);
        }
        pb.close();
        pb.finish()
    };
    let is_visible = |k: usize| visible.is_none_or(|v| v[k]);
    // Hidden wireframe first, so visible faces draw over it.
    if let Some(hc) = style.hidden_edge {
        for (k, f) in faces.iter().enumerate() {
            if !is_visible(k)
                && let Some(path) = path_of(f)
            {
                pm.stroke_path(&path, &paint(hc), &stroke, Transform::identity(), None);
            }
        }
    }
    for (k, f) in faces.iter().enumerate() {
        if is_visible(k)
            && let Some(path) = path_of(f)
        {
            pm.fill_path(
                &path,
                &paint(style.fill),
                FillRule::Winding,
                Transform::identity(),
                None,
            );
            pm.stroke_path(
                &path,
                &paint(style.edge),
                &stroke,
                Transform::identity(),
                None,
            );
        }
    }
    Ok(Rgba::from_pixmap(&pm))
}
