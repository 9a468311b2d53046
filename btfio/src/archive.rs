//! BTF image archives: one image per (light, view) pair, named as UBO2003
//! (`tv…_pv…/tl… pl… tv… pv….jpg|exr`), in a zip file or a folder.
//!
//! Opening indexes the entry names only (no image is decoded); images are
//! decoded on demand, so a tile can be read without the whole BTF in memory.
//! An optional `layout.json` entry (written by this project for layouts
//! other than UBO2003) names the direction list.

use std::collections::HashMap;
use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::os::unix::fs::FileExt;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use planner::Layout;
use rayon::prelude::*;
use tracing::debug;

use crate::codec::{self, RgbImage};
use crate::error::{BtfError, Result};
use crate::naming::{pair_entry_name, parse_pair_name};
use crate::tile::{Rect, TileSamples};

/// The file in an archive that carries a non-default layout.
pub const LAYOUT_ENTRY: &str = "layout.json";

/// Image encoding of an entry, from its extension.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ImageFormat {
    /// 8-bit sRGB, decoded to linear.
    Jpeg,
    /// Linear floating point.
    Exr,
}

impl ImageFormat {
    fn from_name(name: &str) -> Option<Self> {
        let ext = name.rsplit_once('.')?.1.to_ascii_lowercase();
        match ext.as_str() {
            "jpg" | "jpeg" => Some(Self::Jpeg),
            "exr" => Some(Self::Exr),
            _ => None,
        }
    }

    /// The file extension for this format, without the dot (`jpg` or `exr`).
    pub fn extension(&self) -> &'static str {
        match self {
            Self::Jpeg => "jpg",
            Self::Exr => "exr",
        }
    }
}

#[derive(Debug, Clone)]
struct Entry {
    name: String,
    zip_index: usize,
    format: ImageFormat,
}

/// A cloneable positional reader over one open file, so that each thread
/// can hold its own cheap clone of the parsed zip directory.
#[derive(Clone)]
struct SharedFile {
    file: Arc<File>,
    pos: u64,
    len: u64,
}

impl Read for SharedFile {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let n = self.file.read_at(buf, self.pos)?;
        self.pos += n as u64;
        Ok(n)
    }
}

impl Seek for SharedFile {
    fn seek(&mut self, to: SeekFrom) -> std::io::Result<u64> {
        let new = match to {
            SeekFrom::Start(p) => p as i128,
            SeekFrom::End(d) => self.len as i128 + d as i128,
            SeekFrom::Current(d) => self.pos as i128 + d as i128,
        };
        if new < 0 {
            return Err(std::io::Error::new(
                std::io::ErrorKind::InvalidInput,
                "seek before start",
            ));
        }
        self.pos = new as u64;
        Ok(self.pos)
    }
}

enum Container {
    Zip(Mutex<Vec<zip::ZipArchive<SharedFile>>>, zip::ZipArchive<SharedFile>),
    Folder(PathBuf),
    /// A UBO2014 `.btf` file: every pair decoded from SVD factors.
    Dfmf(Box<crate::ubo2014::DfmfBtf>),
}

/// An opened BTF image archive.
pub struct BtfArchive {
    path: PathBuf,
    layout: Layout,
    container: Container,
    entries: HashMap<(usize, usize), Entry>,
    width: usize,
    height: usize,
}

impl std::fmt::Debug for BtfArchive {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("BtfArchive")
            .field("path", &self.path)
            .field("layout", &self.layout.name)
            .field("images", &self.entries.len())
            .field("size", &(self.width, self.height))
            .finish()
    }
}

/// Entry names with their zip indices (folder entries numbered in order).
type EntryNames = Vec<(String, usize)>;

/// The container of a zip file or folder and its entry names (with their
/// zip indices), refusing entries that point outside the archive; `None`
/// for a UBO2014 `.btf` file (opened by `open_dfmf`).
fn open_container(path: &Path) -> Result<Option<(Container, EntryNames)>> {
    let path = path.to_path_buf();
    let meta = std::fs::metadata(&path).map_err(|e| BtfError::Open {
        path: path.clone(),
        source: e,
    })?;
    if !meta.is_dir() && crate::ubo2014::is_dfmf(&path) {
        return Ok(None);
    }
    Ok(Some(if meta.is_dir() {
        let mut names = Vec::new();
        list_folder(&path, &path, &mut names)?;
        names.sort();
        let names = names.into_iter().enumerate().map(|(i, n)| (n, i)).collect();
        (Container::Folder(path.clone()), names)
    } else {
        let file = File::open(&path).map_err(|e| BtfError::Open {
            path: path.clone(),
            source: e,
        })?;
        let reader = SharedFile {
            file: Arc::new(file),
            pos: 0,
            len: meta.len(),
        };
        let zip = zip::ZipArchive::new(reader).map_err(|e| BtfError::NotAnArchive {
            path: path.clone(),
            reason: format!("neither a folder, a readable zip file nor a UBO2014 .btf file ({e})"),
        })?;
        let names: Vec<(String, usize)> = (0..zip.len())
            .filter_map(|i| zip.name_for_index(i).map(|n| (n.to_string(), i)))
            .collect();
        if let Some((bad, _)) = names.iter().find(|(n, _)| is_unsafe_entry_name(n)) {
            return Err(BtfError::NotAnArchive {
                path: path.clone(),
                reason: format!(
                    "entry {:?} has an absolute path or a '..' segment; an archive that points outside itself is refused",
                    bad.chars().take(200).collect::<String>()
                ),
            });
        }
        (Container::Zip(Mutex::new(Vec::new()), zip), names)
    }))
}

impl BtfArchive {
    /// Opens a zip file or folder. The layout is `layout` if given, else the
    /// archive's `layout.json`, else UBO2003.
    pub fn open(path: impl AsRef<Path>, layout: Option<Layout>) -> Result<Self> {
        let path = path.as_ref().to_path_buf();
        let Some((container, names)) = open_container(&path)? else {
            return Self::open_dfmf(path, layout);
        };
        let mut archive = BtfArchive {
            path: path.clone(),
            layout: Layout::ubo2003(),
            container,
            entries: HashMap::new(),
            width: 0,
            height: 0,
        };
        archive.layout = match layout {
            Some(l) => l,
            None => match names
                .iter()
                .find(|(n, _)| n == LAYOUT_ENTRY || n.ends_with("/layout.json"))
            {
                Some((name, idx)) => {
                    let bytes = archive.read_entry(name, *idx)?;
                    serde_json::from_slice::<Layout>(&bytes)
                        .map_err(|e| e.to_string())
                        .and_then(|l| Layout::from_directions(&l.name, l.directions).map_err(|e| e.to_string()))
                        .map_err(|reason| BtfError::Unreadable {
                            archive: path.clone(),
                            entry: name.clone(),
                            reason: format!("layout file: {reason}"),
                        })?
                }
                None => Layout::ubo2003(),
            },
        };
        archive.index(names)?;
        Ok(archive)
    }

    /// Opens a zip file or folder whose layout is the directions its image
    /// names state (whole degrees, sorted by elevation then azimuth, so that
    /// rings are detected): for archives measured on directions no built-in
    /// layout has, such as a rig's slices. A UBO2014 file keeps its own.
    pub fn open_named_directions(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref().to_path_buf();
        let Some((container, names)) = open_container(&path)? else {
            return Self::open_dfmf(path, None);
        };
        let mut dirs = std::collections::BTreeSet::new();
        for (name, _) in &names {
            if ImageFormat::from_name(name).is_none() {
                continue;
            }
            let n = parse_pair_name(name).map_err(|reason| BtfError::BadName {
                archive: path.clone(),
                entry: name.clone(),
                reason,
            })?;
            dirs.insert((n.theta_light, n.phi_light % 360));
            dirs.insert((n.theta_view, n.phi_view % 360));
        }
        let directions = dirs
            .into_iter()
            .map(|(t, p)| planner::Direction::new(t as f64, p as f64))
            .collect();
        let layout = Layout::from_directions("measured", directions).map_err(|e| BtfError::NotAnArchive {
            path: path.clone(),
            reason: format!("its image names give no usable layout: {e}"),
        })?;
        let mut archive = BtfArchive {
            path,
            layout,
            container,
            entries: HashMap::new(),
            width: 0,
            height: 0,
        };
        archive.index(names)?;
        Ok(archive)
    }

    fn open_dfmf(path: PathBuf, layout: Option<Layout>) -> Result<Self> {
        let dfmf = crate::ubo2014::DfmfBtf::open(&path)?;
        if let Some(l) = layout {
            if l.directions != dfmf.layout.directions {
                return Err(BtfError::NotAnArchive {
                    path,
                    reason: format!(
                        "its directions are not those of the requested layout {:?}; a UBO2014 file carries its own",
                        l.name
                    ),
                });
            }
        }
        let n = dfmf.layout.len();
        let mut entries = HashMap::new();
        for l in 0..n {
            for v in 0..n {
                let entry = Entry {
                    name: format!("pair (light {l}, view {v})"),
                    zip_index: l + v * n,
                    format: ImageFormat::Exr,
                };
                entries.insert((l, v), entry);
            }
        }
        Ok(BtfArchive {
            layout: dfmf.layout.clone(),
            width: dfmf.width,
            height: dfmf.height,
            path,
            container: Container::Dfmf(Box::new(dfmf)),
            entries,
        })
    }

    /// The UBO2014 file behind this archive, if it is one.
    pub fn dfmf(&self) -> Option<&crate::ubo2014::DfmfBtf> {
        match &self.container {
            Container::Dfmf(d) => Some(d),
            _ => None,
        }
    }

    /// A one-line description of the container and its compression.
    pub fn describe(&self) -> String {
        match &self.container {
            Container::Zip(..) => format!("zip of {} images", self.format().extension().to_uppercase()),
            Container::Folder(_) => format!("folder of {} images", self.format().extension().to_uppercase()),
            Container::Dfmf(d) => format!(
                "UBO2014 {} (DFMF: per-channel SVD, K = {:?}, {}-byte factors, colour model {:?}, cosine flag {}, {} rotations)",
                d.signature,
                d.components(),
                d.scalar_size(),
                d.color_model,
                d.cosine_flag,
                d.rotations
            ),
        }
    }

    fn index(&mut self, names: Vec<(String, usize)>) -> Result<()> {
        for (name, idx) in names {
            let Some(format) = ImageFormat::from_name(&name) else {
                if !name.ends_with('/') {
                    debug!(entry = %name, "not an image entry, ignored");
                }
                continue;
            };
            let parsed = parse_pair_name(&name).map_err(|reason| BtfError::BadName {
                archive: self.path.clone(),
                entry: name.clone(),
                reason,
            })?;
            let find = |t: u32, p: u32| {
                self.layout
                    .find(t as f64, p as f64)
                    .ok_or_else(|| BtfError::LayoutMismatch {
                        archive: self.path.clone(),
                        entry: name.clone(),
                        theta: t as f64,
                        phi: p as f64,
                        layout: self.layout.name.clone(),
                    })
            };
            let light = find(parsed.theta_light, parsed.phi_light)?;
            let view = find(parsed.theta_view, parsed.phi_view)?;
            let entry = Entry {
                name: name.clone(),
                zip_index: idx,
                format,
            };
            if let Some(prev) = self.entries.insert((light, view), entry) {
                return Err(BtfError::Duplicate {
                    archive: self.path.clone(),
                    first: prev.name,
                    second: name,
                    light,
                    view,
                });
            }
        }
        let Some(first) = self.entries.keys().min().copied() else {
            return Err(BtfError::NotAnArchive {
                path: self.path.clone(),
                reason: "it holds no .jpg or .exr image named like 'tv000_pv000/tl000 pl000 tv000 pv000.jpg'".into(),
            });
        };
        let entry = self.entries[&first].clone();
        let bytes = self.read_entry(&entry.name, entry.zip_index)?;
        let size = match entry.format {
            ImageFormat::Jpeg => codec::jpeg_size(&bytes),
            ImageFormat::Exr => codec::exr_size(&bytes),
        };
        (self.width, self.height) = size.map_err(|reason| BtfError::Unreadable {
            archive: self.path.clone(),
            entry: entry.name.clone(),
            reason,
        })?;
        if self.width == 0 || self.height == 0 || self.width.saturating_mul(self.height) > codec::MAX_PIXELS {
            return Err(BtfError::Unreadable {
                archive: self.path.clone(),
                entry: entry.name,
                reason: format!(
                    "header claims {}×{} px (limit: non-empty, at most {} pixels)",
                    self.width,
                    self.height,
                    codec::MAX_PIXELS
                ),
            });
        }
        Ok(())
    }

    /// The path the archive was opened from.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The direction layout that the (light, view) indices refer to.
    pub fn layout(&self) -> &Layout {
        &self.layout
    }

    /// (width, height) in pixels, from the first image's header.
    pub fn image_size(&self) -> (usize, usize) {
        (self.width, self.height)
    }

    /// Number of images found.
    pub fn image_count(&self) -> usize {
        self.entries.len()
    }

    /// The format of the archive's images (of its first image).
    pub fn format(&self) -> ImageFormat {
        let first = self.entries.keys().min().expect("an opened archive has images");
        self.entries[first].format
    }

    /// Whether the archive holds an image for pair (light, view).
    pub fn has_pair(&self, light: usize, view: usize) -> bool {
        self.entries.contains_key(&(light, view))
    }

    /// Errors naming the first missing pair (with its expected entry name).
    pub fn require_pairs(&self, pairs: &[(usize, usize)]) -> Result<()> {
        for &(l, v) in pairs {
            if !self.has_pair(l, v) {
                return Err(self.missing(l, v));
            }
        }
        Ok(())
    }

    fn missing(&self, light: usize, view: usize) -> BtfError {
        let expected = if light < self.layout.len() && view < self.layout.len() {
            pair_entry_name(&self.layout, light, view, self.format().extension())
        } else {
            format!("(pair outside the {}-direction layout)", self.layout.len())
        };
        BtfError::Missing {
            archive: self.path.clone(),
            light,
            view,
            expected,
        }
    }

    fn read_entry(&self, name: &str, idx: usize) -> Result<Vec<u8>> {
        let unreadable = |reason: String| BtfError::Unreadable {
            archive: self.path.clone(),
            entry: name.to_string(),
            reason,
        };
        match &self.container {
            Container::Dfmf(_) => Err(unreadable("a UBO2014 file has no entries".into())),
            Container::Folder(root) => std::fs::read(root.join(name)).map_err(|e| unreadable(e.to_string())),
            Container::Zip(pool, template) => {
                let mut zip = pool
                    .lock()
                    .map_err(|_| unreadable("zip reader pool poisoned".into()))?
                    .pop()
                    .unwrap_or_else(|| template.clone());
                let result = (|| {
                    let mut f = zip.by_index(idx).map_err(|e| unreadable(e.to_string()))?;
                    let size = f.size();
                    if size > (1 << 31) {
                        return Err(unreadable(format!("entry claims {size} bytes, over the 2 GiB limit")));
                    }
                    // Images are compressed already: an entry that inflates far
                    // beyond its compressed size is a bomb, refused before it is
                    // inflated.
                    let packed = f.compressed_size().max(1);
                    if size > MAX_SMALL_ENTRY && size / packed > MAX_INFLATION {
                        return Err(unreadable(format!(
                            "entry inflates {packed} bytes to {size} ({}×, over the {MAX_INFLATION}× limit for entries \
                             over {} MiB): a zip bomb, not an image",
                            size / packed,
                            MAX_SMALL_ENTRY >> 20
                        )));
                    }
                    // The declared size is a claim: cap what is reserved and what is read
                    // (a zip bomb must not exhaust memory).
                    let mut bytes = Vec::with_capacity((size as usize).min(1 << 24));
                    f.by_ref()
                        .take(size + 1)
                        .read_to_end(&mut bytes)
                        .map_err(|e| unreadable(e.to_string()))?;
                    if bytes.len() as u64 > size {
                        return Err(unreadable(format!("entry inflates beyond its declared {size} bytes")));
                    }
                    Ok(bytes)
                })();
                if let Ok(mut p) = pool.lock() {
                    p.push(zip);
                }
                result
            }
        }
    }

    /// Decodes the image of pair (light, view) to linear RGB, checking its
    /// size and that every value is finite.
    pub fn read_image(&self, light: usize, view: usize) -> Result<RgbImage> {
        let entry = self
            .entries
            .get(&(light, view))
            .ok_or_else(|| self.missing(light, view))?;
        if let Container::Dfmf(d) = &self.container {
            let mut data = Vec::with_capacity(self.width * self.height * 3);
            d.decode_pixels(light, view, 0..self.width * self.height, &mut data)?;
            return self.checked(
                entry,
                RgbImage {
                    width: self.width,
                    height: self.height,
                    data,
                },
            );
        }
        let bytes = self.read_entry(&entry.name, entry.zip_index)?;
        let decoded = match entry.format {
            ImageFormat::Jpeg => codec::decode_jpeg(&bytes),
            ImageFormat::Exr => codec::decode_exr(&bytes),
        }
        .map_err(|reason| BtfError::Unreadable {
            archive: self.path.clone(),
            entry: entry.name.clone(),
            reason,
        })?;
        self.checked(entry, decoded)
    }

    fn checked(&self, entry: &Entry, decoded: RgbImage) -> Result<RgbImage> {
        if (decoded.width, decoded.height) != (self.width, self.height) {
            return Err(BtfError::WrongSize {
                archive: self.path.clone(),
                entry: entry.name.clone(),
                got_w: decoded.width,
                got_h: decoded.height,
                want_w: self.width,
                want_h: self.height,
            });
        }
        if let Some(i) = decoded.data.iter().position(|v| !v.is_finite()) {
            let px = i / 3;
            return Err(BtfError::NonFinite {
                archive: self.path.clone(),
                entry: entry.name.clone(),
                x: px % self.width,
                y: px / self.width,
                channel: i % 3,
                value: decoded.data[i],
            });
        }
        Ok(decoded)
    }

    /// Reads the pixels of `rect` for the given pairs (in order), decoding
    /// images in parallel. Memory: the tile plus one image per thread.
    pub fn read_tile(&self, pairs: &[(usize, usize)], rect: Rect) -> Result<TileSamples> {
        rect.check_within(self.width, self.height)?;
        self.require_pairs(pairs)?;
        if let Container::Dfmf(d) = &self.container {
            // U[pairs] · SxV[tile pixels]ᵀ: only the tile is decoded.
            let w = self.width;
            let pixels =
                (rect.y..rect.y + rect.height).flat_map(move |y| (rect.x..rect.x + rect.width).map(move |x| x + y * w));
            let crops: Vec<Vec<f32>> = pairs
                .par_iter()
                .map(|&(l, v)| {
                    let mut out = Vec::with_capacity(rect.pixels() * 3);
                    d.decode_pixels(l, v, pixels.clone(), &mut out)?;
                    if let Some(i) = out.iter().position(|x| !x.is_finite()) {
                        let px = i / 3;
                        return Err(BtfError::NonFinite {
                            archive: self.path.clone(),
                            entry: format!("pair (light {l}, view {v})"),
                            x: rect.x + px % rect.width,
                            y: rect.y + px / rect.width,
                            channel: i % 3,
                            value: out[i],
                        });
                    }
                    Ok(out)
                })
                .collect::<Result<_>>()?;
            return Ok(TileSamples::from_pair_crops(rect, &crops));
        }
        let crops: Vec<Vec<f32>> = pairs
            .par_iter()
            .map(|&(l, v)| self.read_image(l, v).map(|img| rect.crop(&img)))
            .collect::<Result<_>>()?;
        Ok(TileSamples::from_pair_crops(rect, &crops))
    }
}

fn list_folder(root: &Path, dir: &Path, out: &mut Vec<String>) -> Result<()> {
    let rd = std::fs::read_dir(dir).map_err(|e| BtfError::Open {
        path: dir.to_path_buf(),
        source: e,
    })?;
    for item in rd {
        let item = item.map_err(|e| BtfError::Open {
            path: dir.to_path_buf(),
            source: e,
        })?;
        let p = item.path();
        let ft = item.file_type().map_err(|e| BtfError::Open {
            path: p.clone(),
            source: e,
        })?;
        if ft.is_dir() {
            list_folder(root, &p, out)?;
        } else if let Ok(rel) = p.strip_prefix(root) {
            out.push(rel.to_string_lossy().replace('\\', "/"));
        }
    }
    Ok(())
}

/// Entries up to this size are read whatever their compression ratio.
const MAX_SMALL_ENTRY: u64 = 64 << 20;
/// Largest inflation accepted for bigger entries.
const MAX_INFLATION: u64 = 200;

/// A zip entry name that is absolute or climbs out of the archive.
fn is_unsafe_entry_name(name: &str) -> bool {
    name.starts_with('/')
        || name.starts_with('\\')
        || name.get(1..3).is_some_and(|s| s == ":\\" || s == ":/")
        || name.split(['/', '\\']).any(|seg| seg == "..")
}

#[cfg(test)]
mod entry_name_tests {
    use super::*;

    #[test]
    fn entries_pointing_outside_the_archive_are_refused() {
        for bad in ["../x.jpg", "/abs/x.jpg", "a/../../x", "C:\\x", "..\\x", "\\\\host\\x"] {
            assert!(is_unsafe_entry_name(bad), "{bad}");
        }
        for good in ["tl000 pl000 tv000 pv000.jpg", "a/b/layout.json", "x..y.jpg"] {
            assert!(!is_unsafe_entry_name(good), "{good}");
        }
    }

    #[test]
    fn an_archive_with_a_traversal_entry_is_refused_naming_it() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("evil.zip");
        let mut w = zip::ZipWriter::new(std::fs::File::create(&path).unwrap());
        w.start_file("../evil.jpg", zip::write::SimpleFileOptions::default())
            .unwrap();
        std::io::Write::write_all(&mut w, b"x").unwrap();
        w.finish().unwrap();
        let e = BtfArchive::open(&path, None).unwrap_err().to_string();
        assert!(e.contains("../evil.jpg") && e.contains("evil.zip"), "{e}");
    }

    #[test]
    fn a_zip_bomb_is_refused_before_it_is_inflated() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("bomb.zip");
        let mut w = zip::ZipWriter::new(std::fs::File::create(&path).unwrap());
        let name = crate::naming::pair_entry_name(&Layout::ubo2003(), 0, 0, "jpg");
        let opts = zip::write::SimpleFileOptions::default().compression_method(zip::CompressionMethod::Deflated);
        w.start_file(name.as_str(), opts).unwrap();
        let zeros = vec![0u8; 1 << 20];
        for _ in 0..100 {
            std::io::Write::write_all(&mut w, &zeros).unwrap();
        }
        w.finish().unwrap();
        assert!(std::fs::metadata(&path).unwrap().len() < 1 << 20);
        let e = match BtfArchive::open(&path, None).and_then(|a| a.read_image(0, 0).map(|_| ())) {
            Ok(()) => panic!("a zip bomb was read"),
            Err(e) => e.to_string(),
        };
        assert!(e.contains("zip bomb") && e.contains("bomb.zip"), "{e}");
    }
}
