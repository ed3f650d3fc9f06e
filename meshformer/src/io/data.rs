//! MNIST in its IDX files (raw or gzipped, detected by magic bytes) and ordinary PNG/JPEG
//! images brought into the same 28×28 form.

use crate::error::Error;
use std::io::Read;
use std::path::{Path, PathBuf};

/// Largest data payload accepted from an IDX header (1 GiB); beyond it the header is
/// refused before anything is allocated.
pub const IDX_MAX_BYTES: u64 = 1 << 30;
const IMAGES_MAGIC: u32 = 2051;
const LABELS_MAGIC: u32 = 2049;

/// A stack of grey images, values in [0, 1], row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct Images {
    /// Number of images.
    pub count: usize,
    /// Rows per image.
    pub rows: usize,
    /// Columns per image.
    pub cols: usize,
    /// `count × rows × cols` values.
    pub data: Vec<f32>,
}

impl Images {
    /// Image `i` as a row-major slice.
    pub fn image(&self, i: usize) -> &[f32] {
        let s = self.rows * self.cols;
        &self.data[i * s..(i + 1) * s]
    }
    /// Chunk `c` of `size` consecutive images (the last one may be shorter), as slices.
    pub fn chunk(&self, c: usize, size: usize) -> Vec<&[f32]> {
        (c * size..((c + 1) * size).min(self.count))
            .map(|i| self.image(i))
            .collect()
    }
    /// The first `n` images (or all).
    pub fn take(&self, n: usize) -> Images {
        self.range(0..n)
    }
    /// Images `r` (clamped to those present).
    pub fn range(&self, r: std::ops::Range<usize>) -> Images {
        let hi = r.end.min(self.count);
        let lo = r.start.min(hi);
        let s = self.rows * self.cols;
        Images {
            count: hi - lo,
            rows: self.rows,
            cols: self.cols,
            data: self.data[lo * s..hi * s].to_vec(),
        }
    }
}

/// Which half of MNIST.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Split {
    /// 60,000 training images.
    Train,
    /// 10,000 test images.
    Test,
}

/// The image and label files of a split in an MNIST directory.
pub fn mnist_paths(dir: &Path, split: Split) -> (PathBuf, PathBuf) {
    let p = match split {
        Split::Train => "train",
        Split::Test => "t10k",
    };
    (
        dir.join(format!("{p}-images-idx3-ubyte.gz")),
        dir.join(format!("{p}-labels-idx1-ubyte.gz")),
    )
}

/// The environment variable naming the directory that holds the vendored MNIST files.
pub const DATA_ENV: &str = "MESHFORMER_DATA";

/// Finds a data path. A path that exists, or one outside the vendored `data/mnist`, is
/// returned as it is (a missing file of the user's is named by its loader). A relative
/// `data/mnist[/…]` that is not in the working directory is looked for under
/// `$MESHFORMER_DATA` (the directory holding the MNIST files), then in each parent of the
/// working directory, so that commands run anywhere inside a clone; if it is nowhere,
/// [`Error::DataNotFound`] lists where it looked.
pub fn locate_data(path: &Path) -> Result<PathBuf, Error> {
    let vendored = Path::new("data/mnist");
    let Ok(rest) = path.strip_prefix(vendored) else {
        return Ok(path.to_path_buf());
    };
    if path.exists() {
        return Ok(path.to_path_buf());
    }
    let mut looked = Vec::new();
    if let Some(dir) = std::env::var_os(DATA_ENV) {
        looked.push(PathBuf::from(dir).join(rest));
    }
    if let Ok(cwd) = std::env::current_dir() {
        looked.extend(cwd.ancestors().map(|d| d.join(path)));
    }
    match looked.iter().find(|p| p.exists()) {
        Some(p) => Ok(p.clone()),
        None => Err(Error::DataNotFound {
            path: path.to_path_buf(),
            looked,
        }),
    }
}

/// Loads a split, checking that image and label counts agree.
pub fn load_mnist(dir: &Path, split: Split) -> Result<(Images, Vec<u8>), Error> {
    let (ip, lp) = mnist_paths(dir, split);
    load_pair(&ip, &lp)
}

/// Loads an IDX image file and its label file, checking that the counts agree.
pub fn load_pair(images: &Path, labels: &Path) -> Result<(Images, Vec<u8>), Error> {
    let im = load_idx_images(images)?;
    let lb = load_idx_labels(labels)?;
    if im.count != lb.len() {
        return Err(Error::CountMismatch {
            images_path: images.to_path_buf(),
            images: im.count,
            labels_path: labels.to_path_buf(),
            labels: lb.len(),
        });
    }
    Ok((im, lb))
}

pub(crate) fn read_file(path: &Path) -> Result<Vec<u8>, Error> {
    std::fs::read(path).map_err(|e| Error::io(path, e))
}

/// Parses an IDX file's bytes (gzipped or raw). Returns the dimensions and the payload.
fn parse_idx(
    path: &Path,
    bytes: &[u8],
    magic: u32,
    kind: &'static str,
) -> Result<(Vec<usize>, Vec<u8>), Error> {
    let gz = bytes.len() >= 2 && bytes[0] == 0x1f && bytes[1] == 0x8b;
    let mut reader: Box<dyn Read + '_> = if gz {
        Box::new(flate2::read::GzDecoder::new(bytes))
    } else {
        Box::new(bytes)
    };
    let io = |e: std::io::Error| Error::io(path, e);
    let mut head = [0u8; 4];
    let got = read_up_to(&mut reader, &mut head).map_err(io)?;
    if got < 4 {
        return Err(Error::IdxTruncated {
            path: path.into(),
            expected: 4,
            got: got as u64,
        });
    }
    let found = u32::from_be_bytes(head);
    if found != magic {
        return Err(Error::IdxBadMagic {
            path: path.into(),
            found,
            expected: magic,
            kind,
        });
    }
    let ndims = (magic & 0xff) as usize;
    let mut dims_raw = vec![0u8; 4 * ndims];
    let got = read_up_to(&mut reader, &mut dims_raw).map_err(io)?;
    if got < dims_raw.len() {
        return Err(Error::IdxTruncated {
            path: path.into(),
            expected: (4 + dims_raw.len()) as u64,
            got: (4 + got) as u64,
        });
    }
    let dims: Vec<usize> = dims_raw
        .chunks_exact(4)
        .map(|c| u32::from_be_bytes([c[0], c[1], c[2], c[3]]) as usize)
        .collect();
    let claimed: u128 = dims.iter().map(|&d| d as u128).product();
    if claimed > IDX_MAX_BYTES as u128 {
        return Err(Error::IdxOversizedHeader {
            path: path.into(),
            claimed,
            limit: IDX_MAX_BYTES,
        });
    }
    let header = 4 + dims_raw.len() as u64;
    // Read at most one byte more than promised: growth follows the data actually present.
    let mut payload = Vec::new();
    reader
        .by_ref()
        .take(claimed as u64 + 1)
        .read_to_end(&mut payload)
        .map_err(io)?;
    if (payload.len() as u128) < claimed {
        return Err(Error::IdxTruncated {
            path: path.into(),
            expected: header + claimed as u64,
            got: header + payload.len() as u64,
        });
    }
    if payload.len() as u128 > claimed {
        return Err(Error::IdxTrailingData {
            path: path.into(),
            expected: header + claimed as u64,
        });
    }
    Ok((dims, payload))
}

fn read_up_to(r: &mut dyn Read, buf: &mut [u8]) -> std::io::Result<usize> {
    let mut n = 0;
    while n < buf.len() {
        match r.read(&mut buf[n..])? {
            0 => break,
            k => n += k,
        }
    }
    Ok(n)
}

/// Parses IDX image bytes (magic 2051, u8 pixels) into [0, 1] floats.
pub fn parse_idx_images(path: &Path, bytes: &[u8]) -> Result<Images, Error> {
    let (dims, payload) = parse_idx(path, bytes, IMAGES_MAGIC, "images")?;
    let (count, rows, cols) = (dims[0], dims[1], dims[2]);
    if rows == 0 || cols == 0 {
        return Err(Error::IdxDimensions {
            path: path.into(),
            detail: format!("images of {rows}x{cols} pixels"),
        });
    }
    Ok(Images {
        count,
        rows,
        cols,
        data: payload.iter().map(|&b| b as f32 / 255.0).collect(),
    })
}

/// Parses IDX label bytes (magic 2049).
pub fn parse_idx_labels(path: &Path, bytes: &[u8]) -> Result<Vec<u8>, Error> {
    let (_, payload) = parse_idx(path, bytes, LABELS_MAGIC, "labels")?;
    Ok(payload)
}

/// Loads an IDX image file.
pub fn load_idx_images(path: &Path) -> Result<Images, Error> {
    parse_idx_images(path, &read_file(path)?)
}

/// Loads an IDX label file.
pub fn load_idx_labels(path: &Path) -> Result<Vec<u8>, Error> {
    parse_idx_labels(path, &read_file(path)?)
}

/// Area-averaging resize of a row-major grey image: each output pixel is the mean of the
/// source area it covers (fractional overlaps weighted).
pub fn area_resize(src: &[f32], sw: usize, sh: usize, dw: usize, dh: usize) -> Vec<f32> {
    let (fx, fy) = (sw as f64 / dw as f64, sh as f64 / dh as f64);
    let spans = |n: usize, f: f64, s: usize| -> Vec<Vec<(usize, f64)>> {
        (0..n)
            .map(|i| {
                let (a, b) = (i as f64 * f, (i + 1) as f64 * f);
                let mut v = Vec::new();
                let mut k = a.floor() as usize;
                while (k as f64) < b && k < s {
                    let w = (b.min(k as f64 + 1.0) - a.max(k as f64)).max(0.0);
                    if w > 0.0 {
                        v.push((k, w));
                    }
                    k += 1;
                }
                v
            })
            .collect()
    };
    let (xs, ys) = (spans(dw, fx, sw), spans(dh, fy, sh));
    let mut out = vec![0f32; dw * dh];
    for (r, yr) in ys.iter().enumerate() {
        for (c, xc) in xs.iter().enumerate() {
            let (mut acc, mut wsum) = (0.0, 0.0);
            for &(y, wy) in yr {
                for &(x, wx) in xc {
                    acc += src[y * sw + x] as f64 * wx * wy;
                    wsum += wx * wy;
                }
            }
            out[r * dw + c] = if wsum > 0.0 { (acc / wsum) as f32 } else { 0.0 };
        }
    }
    out
}

/// Every image resampled bilinearly to `factor` times its rows and columns (half-pixel
/// centres, values kept in [0, 1]).
pub fn upsample(images: &Images, factor: usize) -> Result<Images, Error> {
    let (rows, cols) = (images.rows * factor, images.cols * factor);
    let mut data = Vec::with_capacity(images.count * rows * cols);
    let mut out = Vec::new();
    for i in 0..images.count {
        let src: Vec<f64> = images.image(i).iter().map(|&v| v as f64).collect();
        soft_raster::resample_bilinear_into(&src, images.cols, images.rows, cols, rows, &mut out)?;
        data.extend(out.iter().map(|&v| v.clamp(0.0, 1.0) as f32));
    }
    Ok(Images {
        count: images.count,
        rows,
        cols,
        data,
    })
}

/// A point of a `width × height` image's pixel frame (x right, y down, origin at the
/// top-left corner, pixel `(r, c)` centred at `(c + 0.5, r + 0.5)`) in its NDC (the image
/// covering `[-1, 1]²`).
pub fn pixel_to_ndc(p: [f64; 2], width: usize, height: usize) -> [f64; 2] {
    [
        -1.0 + 2.0 * p[0] / width as f64,
        -1.0 + 2.0 * p[1] / height as f64,
    ]
}

/// The inverse of [`pixel_to_ndc`].
pub fn ndc_to_pixel(p: [f64; 2], width: usize, height: usize) -> [f64; 2] {
    [
        (p[0] + 1.0) * width as f64 / 2.0,
        (p[1] + 1.0) * height as f64 / 2.0,
    ]
}

pub use crate::model::VIEW_SIDE;

/// How a native image's pixel frame maps into the model's 28×28 view: per axis,
/// `view = (native − origin)·scale + offset`, in pixel-frame units (pixel `(r, c)` spans
/// `[c, c + 1] × [r, r + 1]`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ViewTransform {
    /// Native pixel-frame point that maps to `offset` (the crop's corner).
    pub origin: [f64; 2],
    /// View pixels per native pixel, x and y.
    pub scale: [f64; 2],
    /// Where `origin` lands in the view.
    pub offset: [f64; 2],
}

impl ViewTransform {
    /// The identity (a 28×28 image is its own view).
    pub const IDENTITY: ViewTransform = ViewTransform {
        origin: [0.0, 0.0],
        scale: [1.0, 1.0],
        offset: [0.0, 0.0],
    };

    /// A view pixel-frame point in the native pixel frame.
    pub fn to_native(&self, p: [f64; 2]) -> [f64; 2] {
        [0, 1].map(|a| (p[a] - self.offset[a]) / self.scale[a] + self.origin[a])
    }
}

/// The ink of a grey image (row-major, values in [0, 1]) as MNIST has it, light on dark:
/// inverted when its border is mostly light.
pub fn ink_image(grey: &[f32], width: usize, height: usize) -> Vec<f32> {
    let border: Vec<f32> = (0..height)
        .flat_map(|r| (0..width).map(move |c| (r, c)))
        .filter(|&(r, c)| r == 0 || c == 0 || r + 1 == height || c + 1 == width)
        .map(|(r, c)| grey[r * width + c])
        .collect();
    let border_mean = border.iter().sum::<f32>() / border.len().max(1) as f32;
    if border_mean > 0.5 {
        grey.iter().map(|v| 1.0 - v).collect()
    } else {
        grey.to_vec()
    }
}

/// Brings an image that is already ink-light ([`ink_image`]) into MNIST's 28×28 form, the
/// way MNIST was made, with the transform from its pixel frame to the view's: crop to the
/// ink (values > 0.1 of the maximum); resize with area averaging so the longer side is 20
/// pixels, keeping the aspect ratio; paste into a 28×28 frame so that the centre of mass
/// lands on the frame's centre (rounded to whole pixels). A blank image gives a blank frame.
pub fn mnist_view(g: &[f32], width: usize, height: usize) -> (Vec<f32>, ViewTransform) {
    let max = g.iter().cloned().fold(0.0f32, f32::max);
    let mut out = vec![0f32; VIEW_SIDE * VIEW_SIDE];
    if max <= 0.0 {
        return (out, ViewTransform::IDENTITY);
    }
    let (mut r0, mut r1, mut c0, mut c1) = (height, 0, width, 0);
    for r in 0..height {
        for c in 0..width {
            if g[r * width + c] > 0.1 * max {
                r0 = r0.min(r);
                r1 = r1.max(r + 1);
                c0 = c0.min(c);
                c1 = c1.max(c + 1);
            }
        }
    }
    let (cw, ch) = (c1 - c0, r1 - r0);
    let crop: Vec<f32> = (r0..r1)
        .flat_map(|r| (c0..c1).map(move |c| (r, c)))
        .map(|(r, c)| g[r * width + c])
        .collect();
    let s = 20.0 / cw.max(ch) as f64;
    let (nw, nh) = (
        ((cw as f64 * s).round() as usize).clamp(1, 20),
        ((ch as f64 * s).round() as usize).clamp(1, 20),
    );
    let small = area_resize(&crop, cw, ch, nw, nh);
    let (mut m, mut mx, mut my) = (0.0f64, 0.0f64, 0.0f64);
    for r in 0..nh {
        for c in 0..nw {
            let v = small[r * nw + c] as f64;
            m += v;
            mx += v * (c as f64 + 0.5);
            my += v * (r as f64 + 0.5);
        }
    }
    let (cx, cy) = if m > 0.0 {
        (mx / m, my / m)
    } else {
        (nw as f64 / 2.0, nh as f64 / 2.0)
    };
    let half = (VIEW_SIDE / 2) as f64;
    let ox = (half - cx).round() as i64;
    let oy = (half - cy).round() as i64;
    for r in 0..nh {
        for c in 0..nw {
            let (y, x) = (r as i64 + oy, c as i64 + ox);
            if (0..VIEW_SIDE as i64).contains(&y) && (0..VIEW_SIDE as i64).contains(&x) {
                out[y as usize * VIEW_SIDE + x as usize] = small[r * nw + c].clamp(0.0, 1.0);
            }
        }
    }
    let transform = ViewTransform {
        origin: [c0 as f64, r0 as f64],
        scale: [nw as f64 / cw as f64, nh as f64 / ch as f64],
        offset: [ox as f64, oy as f64],
    };
    (out, transform)
}

/// An image at its own resolution: ink intensities in [0, 1] (light ink on dark, as
/// [`ink_image`] makes them), row-major `height × width`.
#[derive(Debug, Clone, PartialEq)]
pub struct NativeImage {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// `height × width` ink values.
    pub pixels: Vec<f32>,
}

impl NativeImage {
    /// The model's 28×28 view of the image and the transform from the image's pixel frame
    /// into it: the image itself when it is 28×28 (MNIST's own frame), else [`mnist_view`].
    pub fn view(&self) -> (Vec<f32>, ViewTransform) {
        if self.width == VIEW_SIDE && self.height == VIEW_SIDE {
            (self.pixels.clone(), ViewTransform::IDENTITY)
        } else {
            mnist_view(&self.pixels, self.width, self.height)
        }
    }

    /// The pixels that are ink: at or above `threshold` (the meshers' and the metrics' 0.5).
    pub fn ink_mask(&self, threshold: f64) -> Vec<bool> {
        mesh_metrics::threshold(&self.pixels, threshold)
    }
}

/// Decodes a PNG or JPEG (grey or colour) on bytes already read and brings it into MNIST's
/// form: [`decode_native`], then its 28×28 view ([`mnist_view`]).
pub fn decode_picture(path: &Path, bytes: &[u8]) -> Result<Vec<f32>, Error> {
    Ok(decode_native(path, bytes)?.view().0)
}

/// Decodes a PNG or JPEG at its own resolution: colour to luma, transparency composited
/// over white paper, then [`ink_image`].
pub fn load_native(path: &Path) -> Result<NativeImage, Error> {
    let bytes = read_file(path)?;
    decode_native(path, &bytes)
}

/// Largest picture accepted, in pixels (16 megapixels); larger ones are refused before
/// they are decoded into floats.
pub const PICTURE_MAX_PIXELS: u64 = 1 << 24;

/// [`load_native`] on bytes already read.
pub fn decode_native(path: &Path, bytes: &[u8]) -> Result<NativeImage, Error> {
    Ok(decode_picture_colours(path, bytes)?.0)
}

/// [`decode_native`], and the picture's colours (RGBA, row-major) when it has any pixel
/// whose red, green and blue differ: what tells a colour label image's regions apart where
/// two colours have the same luma. `None` for a grey picture, whose grey levels do.
pub fn decode_picture_colours(
    path: &Path,
    bytes: &[u8],
) -> Result<(NativeImage, Option<Vec<[u8; 4]>>), Error> {
    let image_error = |e: image::ImageError| Error::Image {
        path: path.into(),
        detail: e.to_string(),
    };
    let reader = || {
        image::ImageReader::new(std::io::Cursor::new(bytes))
            .with_guessed_format()
            .map_err(|e| Error::Image {
                path: path.into(),
                detail: e.to_string(),
            })
    };
    let (w, h) = reader()?.into_dimensions().map_err(image_error)?;
    let (w, h) = (w as usize, h as usize);
    if w == 0 || h == 0 {
        return Err(Error::Image {
            path: path.into(),
            detail: "empty image".into(),
        });
    }
    if (w as u64) * (h as u64) > PICTURE_MAX_PIXELS {
        return Err(Error::Image {
            path: path.into(),
            detail: format!("{w}x{h} is more than {PICTURE_MAX_PIXELS} pixels"),
        });
    }
    let img = reader()?.decode().map_err(image_error)?;
    let colours = img.color().has_color().then(|| img.to_rgba8());
    let colours = colours
        .filter(|c| c.pixels().any(|p| p.0[0] != p.0[1] || p.0[1] != p.0[2]))
        .map(|c| c.pixels().map(|p| p.0).collect());
    let image = ink_of_rgba(img.to_rgba32f().pixels().map(|p| p.0), w, h);
    Ok((image, colours))
}

/// The ink of an RGBA picture (values in [0, 1], row-major): luma, transparency composited
/// over white paper, then [`ink_image`].
fn ink_of_rgba(pixels: impl Iterator<Item = [f32; 4]>, width: usize, height: usize) -> NativeImage {
    let grey: Vec<f32> = pixels
        .map(|[r, g, b, a]| {
            // The image crate's luma weights (Rec. 709), as its grey conversion uses.
            let luma = 0.2126 * r + 0.7152 * g + 0.0722 * b;
            (a * luma + (1.0 - a)).clamp(0.0, 1.0)
        })
        .collect();
    NativeImage {
        width,
        height,
        pixels: ink_image(&grey, width, height),
    }
}

/// The ink of an 8-bit RGBA picture given as pixels (row-major `height × width`), as
/// [`decode_picture_colours`] reads a file of those pixels: for a colour label image held
/// in memory (the library's `mesh_colour_regions`).
///
/// ```
/// use meshformer::data::colour_picture;
/// // Black ink on white paper: the ink is 1 where the picture is black.
/// let (black, white) = ([0, 0, 0, 255], [255, 255, 255, 255]);
/// let im = colour_picture(3, 1, &[black, white, white])?;
/// assert_eq!(im.pixels, vec![1.0, 0.0, 0.0]);
/// # Ok::<(), meshformer::Error>(())
/// ```
pub fn colour_picture(width: usize, height: usize, rgba: &[[u8; 4]]) -> Result<NativeImage, Error> {
    if rgba.len() != width * height || rgba.is_empty() {
        return Err(Error::Length {
            what: "pixels",
            got: rgba.len(),
            expected: width * height,
            of: "picture (at least one)",
        });
    }
    let px = rgba.iter().map(|p| p.map(|c| f32::from(c) / 255.0));
    Ok(ink_of_rgba(px, width, height))
}
