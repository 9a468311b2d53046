//! Bonn UBO2014 `.btf` files, DFMF variant (`!DFMF08FCR`, and `!DFMF08FC`
//! without the rotation block): per colour channel a truncated SVD of the
//! BTF matrix, `value(pair, pixel) = Σ_k U[pair][k] · SxV[pixel][k]`.
//!
//! Field meanings follow the two public readers: Bonn's btflib (MATLAB,
//! `matlab/@btf/private/read_ubo_dfmf.m`, `read_common_header.m`,
//! `read_meta_data.m`, `read_bidir_sampling.m`, `undecorrelate.m`,
//! `decode_dfmf_texel.m`) and `btf.hh` (Z. Velinov, bundled by
//! btf-extractor: `LoadBTF`, `BTFFetchSpectrum`, `YUVToRGB`). Where they
//! disagree btflib is followed (it is Bonn's own); each field below says
//! where its meaning comes from. All numbers are little-endian, unpadded.
//!
//! Decoding is lazy: opening reads the header and the direction factors U
//! (small: pairs × K per channel); the pixel factors S×V are read on first
//! use; a tile is `U[pairs] · SxV[tile pixels]ᵀ`. The full BTF is never in
//! memory. Every size in the header is checked against the file's length
//! before anything is allocated.

use std::fs::File;
use std::os::unix::fs::FileExt;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use planner::{Direction, Layout};

use crate::error::{BtfError, Result};

/// What a file starts with (btf.hh `LoadBTF`: '!' then the FOURCC "DFMF";
/// btflib `ubo_btf_signatures.m`).
pub const SIGNATURE: &[u8; 9] = b"!DFMF08FC";
/// Limits on header claims (far above UBO2014's 151 directions, K ≤ 100s;
/// the archive index holds one entry per pair, so 4096² at most).
const MAX_DIRECTIONS: u64 = 4096;
const MAX_COMPONENTS: u64 = 65_536;
const MAX_CHANNELS: u64 = 16;
/// Largest S×V factor held for one channel.
const MAX_FACTOR_BYTES: u64 = 8 << 30;
/// `drr_eps` of btflib `undecorrelate.m` (fixed: DFMF files do not store it).
const LOG_EPS: f64 = 1e-5;
/// YUV → RGB (btflib `undecorrelate.m` `mat_YUV2RGB`, same numbers in btf.hh `YUVToRGB`).
const YUV_TO_RGB: [[f64; 3]; 3] = [[1.0, 0.0, 1.13983], [1.0, -0.39465, -0.5806], [1.0, 2.03211, 0.0]];

/// Colour models this reader decodes (btflib `undecorrelate.m` numbering).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ColorModel {
    /// 0: the channels are R, G, B.
    Rgb,
    /// 11: c0 = ln(Y + ε), c1 = U / (Y + ε), c2 = V / (Y + ε) (YUV of BT.601).
    LogYuv,
}

#[derive(Debug, Clone)]
struct Channel {
    name: String,
    scalar_size: u8,
    k: usize,
    u_offset: u64,
    sxv_offset: u64,
}

/// An opened DFMF file.
pub struct DfmfBtf {
    path: PathBuf,
    file: File,
    /// The file's signature: `!DFMF08FC`, or `!DFMF08FCR` with a rotation block.
    pub signature: String,
    /// Version of the meta block (btflib `read_meta_data.m`).
    pub version: u32,
    /// The direction layout, one list for lights and views (UBO2003 when the file's match it).
    pub layout: Layout,
    /// Number of light directions.
    pub n_lights: usize,
    /// Number of view directions.
    pub n_views: usize,
    /// Image width in pixels.
    pub width: usize,
    /// Image height in pixels.
    pub height: usize,
    /// How the three channels encode colour.
    pub color_model: ColorModel,
    /// Whether cos θ of the light was multiplied into the data (decoding divides it out).
    pub cosine_flag: bool,
    /// Number of rotations in the rotation block (skipped; 0 without one).
    pub rotations: usize,
    channels: Vec<Channel>,
    /// Per channel: `n_lights·n_views × k`, row = pair `l + v·nL`.
    u: Vec<Vec<f32>>,
    /// Per channel, read on first use: `W·H × k`, row = pixel `x + y·W`.
    sxv: Vec<OnceLock<std::result::Result<Vec<f32>, String>>>,
    /// cos θ of each light (for the cosine flag).
    cos_light: Vec<f64>,
}

impl std::fmt::Debug for DfmfBtf {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("DfmfBtf")
            .field("path", &self.path)
            .field("lights", &self.n_lights)
            .field("views", &self.n_views)
            .field("size", &(self.width, self.height))
            .finish()
    }
}

/// A bounds-checked little-endian reader over the file.
struct Cursor<'a> {
    file: &'a File,
    path: &'a Path,
    pos: u64,
    len: u64,
}

impl Cursor<'_> {
    fn err(&self, field: &str, reason: impl std::fmt::Display) -> BtfError {
        BtfError::Unreadable {
            archive: self.path.to_path_buf(),
            entry: format!("UBO2014 header field {field} at byte {}", self.pos),
            reason: reason.to_string(),
        }
    }

    fn bytes(&mut self, n: u64, field: &str) -> Result<Vec<u8>> {
        if self.pos.checked_add(n).is_none_or(|end| end > self.len) {
            return Err(self.err(
                field,
                format!("needs {n} bytes but the file ends at byte {} (truncated?)", self.len),
            ));
        }
        let mut buf = vec![0u8; n as usize];
        self.file
            .read_exact_at(&mut buf, self.pos)
            .map_err(|e| self.err(field, e))?;
        self.pos += n;
        Ok(buf)
    }

    fn skip(&mut self, n: u64, field: &str) -> Result<()> {
        if self.pos.checked_add(n).is_none_or(|end| end > self.len) {
            return Err(self.err(
                field,
                format!("claims {n} bytes but the file ends at byte {} (truncated?)", self.len),
            ));
        }
        self.pos += n;
        Ok(())
    }

    fn u8(&mut self, field: &str) -> Result<u8> {
        Ok(self.bytes(1, field)?[0])
    }

    fn u32(&mut self, field: &str) -> Result<u32> {
        Ok(u32::from_le_bytes(self.bytes(4, field)?.try_into().expect("4 bytes")))
    }

    fn f32(&mut self, field: &str) -> Result<f32> {
        Ok(f32::from_le_bytes(self.bytes(4, field)?.try_into().expect("4 bytes")))
    }

    /// A count field, checked against a limit.
    fn count(&mut self, field: &str, min: u64, max: u64) -> Result<u64> {
        let at = self.pos;
        let v = self.u32(field)? as u64;
        if v < min || v > max {
            self.pos = at;
            return Err(self.err(field, format!("{v} is outside {min}…{max}")));
        }
        Ok(v)
    }
}

fn scalar(bytes: &[u8], size: u8) -> f64 {
    match size {
        2 => half::f16::from_le_bytes([bytes[0], bytes[1]]).to_f64(),
        4 => f32::from_le_bytes(bytes.try_into().expect("4 bytes")) as f64,
        _ => f64::from_le_bytes(bytes.try_into().expect("8 bytes")),
    }
}

/// Decodes a factor block, refusing non-finite values (named by row/column).
fn decode_factor(
    bytes: &[u8],
    size: u8,
    k: usize,
    what: &dyn Fn(usize, usize) -> String,
) -> std::result::Result<Vec<f32>, String> {
    let mut out = Vec::with_capacity(bytes.len() / size as usize);
    for (i, c) in bytes.chunks_exact(size as usize).enumerate() {
        let v = scalar(c, size);
        if !v.is_finite() {
            return Err(format!("{} is {v}", what(i / k, i % k)));
        }
        out.push(v as f32);
    }
    Ok(out)
}

/// Whether a file starts with the DFMF signature.
pub fn is_dfmf(path: &Path) -> bool {
    let mut head = [0u8; 9];
    File::open(path).and_then(|f| f.read_exact_at(&mut head, 0)).is_ok() && &head == SIGNATURE
}

fn directions(raw: &[(f32, f32)]) -> Vec<Direction> {
    raw.iter()
        .map(|&(t, p)| Direction::new((t as f64).to_degrees().clamp(0.0, 90.0), (p as f64).to_degrees()))
        .collect()
}

impl DfmfBtf {
    /// Opens a DFMF file: reads and checks the header and reads the direction
    /// factors U (S×V is read on first use).
    pub fn open(path: &Path) -> Result<Self> {
        let file = File::open(path).map_err(|e| BtfError::Open {
            path: path.to_path_buf(),
            source: e,
        })?;
        let len = file
            .metadata()
            .map_err(|e| BtfError::Open {
                path: path.to_path_buf(),
                source: e,
            })?
            .len();
        let mut c = Cursor {
            file: &file,
            path,
            pos: 0,
            len,
        };
        // Signature, then an optional 'R' for the rotation block (btf.hh
        // `read_common` peeks for 'R'; btflib `read_common_header`).
        let sig = c.bytes(9, "signature")?;
        if sig != SIGNATURE {
            return Err(c.err(
                "signature",
                format!("{:?} is not {:?}", String::from_utf8_lossy(&sig), "!DFMF08FC"),
            ));
        }
        let has_rotations = c.pos < len && c.bytes(1, "signature")?[0] == b'R';
        if !has_rotations {
            c.pos = 9;
        }
        // Meta block (btflib `read_meta_data.m`, btf.hh `BTFCommonHeader`):
        // its size includes the size field and is checked at the end.
        let meta_start = c.pos;
        let meta_size = c.count("meta block size", 8, 1 << 20)?;
        let version = c.u32("meta version")?;
        c.skip(3 * 80, "measurement setup, sensor and light source strings")?;
        c.skip(4, "ppmm")?; // pixels per mm (geometry only, btflib btf.m)
        c.skip(12, "rgb scale")?; // read but never applied by either reader
        let cosine_flag = if version > 1 { c.u32("cosine flag")? != 0 } else { false };
        if version > 2 {
            let n = c.count("xml length", 0, meta_size)?;
            c.skip(n, "xml")?;
        }
        let mut names = vec!["R".to_string(), "G".to_string(), "B".to_string()];
        if version > 3 {
            let n = c.count("channel count", 1, MAX_CHANNELS)?;
            names.clear();
            for i in 0..n {
                let l = c.count(&format!("channel {i} name length"), 0, 256)?;
                names.push(String::from_utf8_lossy(&c.bytes(l, "channel name")?).into_owned());
            }
        }
        if c.pos - meta_start != meta_size {
            return Err(c.err(
                "meta block size",
                format!("says {meta_size} bytes but its fields take {}", c.pos - meta_start),
            ));
        }
        if names.len() != 3 {
            return Err(c.err(
                "channel count",
                format!("{} channels: only 3-channel (colour) files are supported", names.len()),
            ));
        }
        // Bidirectional sampling (btflib `read_bidir_sampling.m`): views, each
        // followed by the (repeated) light list; readers keep the first copy.
        let n_views = c.count("view count", 1, MAX_DIRECTIONS)? as usize;
        let mut views = Vec::with_capacity(n_views);
        let mut lights: Vec<(f32, f32)> = Vec::new();
        let mut n_lights = 0usize;
        for v in 0..n_views {
            let t = c.f32("view θ")?;
            let p = c.f32("view φ")?;
            views.push((t, p));
            let nl = c.count(&format!("light count of view {v}"), 1, MAX_DIRECTIONS)? as usize;
            if v == 0 {
                n_lights = nl;
                // The rest of the direction block must fit before it is read.
                let rest = (n_views as u64 - 1) * (12 + 8 * nl as u64) + 8 * nl as u64;
                if c.pos + rest > len {
                    return Err(c.err(
                        "direction lists",
                        format!("{n_views} views × {nl} lights do not fit the file"),
                    ));
                }
                for _ in 0..nl {
                    lights.push((c.f32("light θ")?, c.f32("light φ")?));
                }
            } else if nl != n_lights {
                return Err(c.err(
                    "light count",
                    format!("view {v} has {nl} lights, view 0 has {n_lights}"),
                ));
            } else {
                c.skip(8 * nl as u64, "light list")?;
            }
        }
        for (i, &(t, p)) in views.iter().chain(&lights).enumerate() {
            if !t.is_finite() || !p.is_finite() || !(-1e-4..=std::f32::consts::FRAC_PI_2 + 1e-4).contains(&t) {
                return Err(c.err("directions", format!("direction {i} has θ = {t} rad, φ = {p} rad")));
            }
        }
        let width = c.count("image width", 1, 1 << 20)? as usize;
        let height = c.count("image height", 1, 1 << 20)? as usize;
        if width * height > crate::codec::MAX_PIXELS {
            return Err(c.err(
                "image size",
                format!(
                    "{width}×{height} px is over the {}-pixel limit",
                    crate::codec::MAX_PIXELS
                ),
            ));
        }
        let mut rotations = 0;
        if has_rotations {
            // btf.hh: Matrix3 {tangent, binormal, normal} per rotation.
            rotations = c.count("rotation count", 0, width as u64 * height as u64)? as usize;
            c.skip(36 * rotations as u64, "rotations")?;
        }
        // DFMF block (btflib `read_ubo_dfmf.m`, btf.hh `case 'DFMF'`).
        c.skip(4, "component count")?; // max K over channels, informational
        let model = c.u32("colour model")? as i32;
        let color_model = match model {
            0 => ColorModel::Rgb,
            11 => ColorModel::LogYuv,
            m => {
                return Err(c.err(
                    "colour model",
                    format!("{m} is not supported (0 = RGB and 11 = log-YUV are)"),
                ))
            }
        };
        c.skip(12 + 36, "colour mean and matrix")?; // used by model 3 (PCA) only
        let rows = (n_lights * n_views) as u64;
        let cols = (width * height) as u64;
        let mut channels = Vec::new();
        for name in &names {
            let f = |s: &str| format!("channel {name} {s}");
            let scalar_size = c.u8(&f("scalar size"))?;
            if ![2, 4, 8].contains(&scalar_size) {
                c.pos -= 1;
                return Err(c.err(
                    &f("scalar size"),
                    format!("{scalar_size} is not 2 (half), 4 (f32) or 8 (f64)"),
                ));
            }
            let k = c.count(&f("K"), 1, MAX_COMPONENTS)?;
            let r = c.u32(&f("rows"))? as u64;
            let cl = c.u32(&f("columns"))? as u64;
            if (r, cl) != (rows, cols) {
                return Err(c.err(
                    &f("factor shape"),
                    format!("U has {r} rows and S×V {cl}; expected {rows} direction pairs and {cols} pixels (the transposed layout is not supported)"),
                ));
            }
            let ss = scalar_size as u64;
            c.skip(ss * k, &f("singular values"))?; // already folded into S×V
            let u_offset = c.pos;
            c.skip(ss * k * rows, &f("U"))?;
            let sxv_offset = c.pos;
            c.skip(ss * k * cols, &f("S×V"))?;
            if ss * k * cols > MAX_FACTOR_BYTES {
                return Err(c.err(
                    &f("S×V"),
                    format!("{} bytes, over the {} GiB limit", ss * k * cols, MAX_FACTOR_BYTES >> 30),
                ));
            }
            channels.push(Channel {
                name: name.clone(),
                scalar_size,
                k: k as usize,
                u_offset,
                sxv_offset,
            });
        }
        if c.pos != len {
            return Err(c.err("end of file", format!("{} bytes follow the last channel", len - c.pos)));
        }
        // One direction list for lights and views: this project's layouts
        // index both by the same list (the HU image is n × n).
        if views != lights {
            return Err(BtfError::NotAnArchive {
                path: path.to_path_buf(),
                reason: format!(
                    "its {n_views} view and {n_lights} light directions differ; layouts here use one list for both"
                ),
            });
        }
        let dirs = directions(&lights);
        let ubo = Layout::ubo2003();
        let same_as_ubo2003 = dirs.len() == ubo.len()
            && dirs.iter().zip(&ubo.directions).all(|(a, b)| {
                (a.theta_deg - b.theta_deg).abs() < 0.01
                    && ((a.phi_deg - b.phi_deg + 540.0).rem_euclid(360.0) - 180.0).abs() < 0.01
            });
        let layout = if same_as_ubo2003 {
            ubo
        } else {
            let stem = path
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default();
            Layout::from_directions(&format!("ubo2014:{stem}"), dirs)?
        };
        let cos_light = lights.iter().map(|&(t, _)| (t as f64).cos()).collect();
        let mut me = DfmfBtf {
            path: path.to_path_buf(),
            file,
            signature: if has_rotations { "!DFMF08FCR" } else { "!DFMF08FC" }.into(),
            version,
            layout,
            n_lights,
            n_views,
            width,
            height,
            color_model,
            cosine_flag,
            rotations,
            sxv: channels.iter().map(|_| OnceLock::new()).collect(),
            channels,
            u: Vec::new(),
            cos_light,
        };
        let u = (0..me.channels.len())
            .map(|i| me.read_factor(i, true))
            .collect::<Result<Vec<_>>>()?;
        me.u = u;
        Ok(me)
    }

    fn read_factor(&self, ch: usize, u: bool) -> Result<Vec<f32>> {
        let c = &self.channels[ch];
        let (offset, rows) = if u {
            (c.u_offset, self.n_lights * self.n_views)
        } else {
            (c.sxv_offset, self.width * self.height)
        };
        let mut bytes = vec![0u8; rows * c.k * c.scalar_size as usize];
        let field = format!("channel {} {}", c.name, if u { "U" } else { "S×V" });
        self.file
            .read_exact_at(&mut bytes, offset)
            .map_err(|e| self.unreadable(&field, e.to_string()))?;
        let (nl, w) = (self.n_lights, self.width);
        let what = |row: usize, k: usize| {
            if u {
                format!("{field} (light {}, view {}) component {k}", row % nl, row / nl)
            } else {
                format!("{field} pixel (x {}, y {}) component {k}", row % w, row / w)
            }
        };
        decode_factor(&bytes, c.scalar_size, c.k, &what).map_err(|reason| self.unreadable(&field, reason))
    }

    fn unreadable(&self, field: &str, reason: String) -> BtfError {
        BtfError::Unreadable {
            archive: self.path.clone(),
            entry: field.to_string(),
            reason,
        }
    }

    fn sxv(&self, ch: usize) -> Result<&[f32]> {
        self.sxv[ch]
            .get_or_init(|| self.read_factor(ch, false).map_err(|e| e.to_string()))
            .as_deref()
            .map_err(|reason| self.unreadable(&format!("channel {} S×V", self.channels[ch].name), reason.clone()))
    }

    /// K per channel.
    pub fn components(&self) -> Vec<usize> {
        self.channels.iter().map(|c| c.k).collect()
    }

    /// Bytes per factor value (2, 4 or 8) of the first channel.
    pub fn scalar_size(&self) -> u8 {
        self.channels[0].scalar_size
    }

    /// Decoded linear RGB of the given pixels (image indices `x + y·W`)
    /// for pair (light, view), appended to `out`.
    pub fn decode_pixels(
        &self,
        light: usize,
        view: usize,
        pixels: impl Iterator<Item = usize> + Clone,
        out: &mut Vec<f32>,
    ) -> Result<()> {
        let row = light + view * self.n_lights;
        let factors: Vec<(&[f32], &[f32], usize)> = (0..3)
            .map(|ch| {
                let k = self.channels[ch].k;
                Ok((&self.u[ch][row * k..(row + 1) * k], self.sxv(ch)?, k))
            })
            .collect::<Result<_>>()?;
        let cos = self.cos_light[light].max(1e-3);
        for p in pixels {
            let mut c = [0f64; 3];
            for (ch, (u, sxv, k)) in factors.iter().enumerate() {
                let v = &sxv[p * k..(p + 1) * k];
                c[ch] = u.iter().zip(v).map(|(a, b)| *a as f64 * *b as f64).sum();
            }
            let mut rgb = match self.color_model {
                ColorModel::Rgb => c,
                ColorModel::LogYuv => {
                    // btflib undecorrelate.m, model 11 (btf.hh's variant adds ε
                    // to U, V and clamps to [0, 1]; btflib is followed).
                    let e = c[0].exp();
                    let yuv = [e - LOG_EPS, c[1] * e, c[2] * e];
                    YUV_TO_RGB.map(|m| m[0] * yuv[0] + m[1] * yuv[1] + m[2] * yuv[2])
                }
            };
            if self.cosine_flag {
                // cos θ_light was multiplied into the data (read_meta_data.m); btflib divides it out.
                rgb = rgb.map(|v| v / cos);
            }
            out.extend(rgb.iter().map(|&v| v as f32));
        }
        Ok(())
    }
}
