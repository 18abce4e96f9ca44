//! Opening a bundle: memory-map, validate everything, then hand out planes without copying.

use super::header::{HEADER_BYTES, Header, Layout};
use super::{BundleError, Meta};
use crate::bake::{PixelClass, Precision};
use crate::dome::Dome;
use half::f16;
use memmap2::Mmap;
use std::ops::Range;
use std::path::{Path, PathBuf};

/// One stored plane: the values of one cell over one tile's pixels, and the factor that turns them
/// into transport (`T = value · scale`).
#[derive(Debug, Clone, Copy)]
pub enum Plane<'a> {
    /// Half floats.
    F16(&'a [f16], f32),
    /// Single floats.
    F32(&'a [f32], f32),
}

impl Plane<'_> {
    /// The scale of the plane.
    pub fn scale(&self) -> f32 {
        match self {
            Plane::F16(_, s) | Plane::F32(_, s) => *s,
        }
    }

    /// Number of values.
    pub fn len(&self) -> usize {
        match self {
            Plane::F16(v, _) => v.len(),
            Plane::F32(v, _) => v.len(),
        }
    }

    /// Whether the plane has no values.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Value `k` as transport (scale applied).
    pub fn get(&self, k: usize) -> f32 {
        match self {
            Plane::F16(v, s) => v[k].to_f32() * s,
            Plane::F32(v, s) => v[k] * s,
        }
    }
}

/// An open, validated bundle.
#[derive(Debug)]
pub struct Bundle {
    path: PathBuf,
    map: Mmap,
    header: Header,
    layout: Layout,
    meta: Meta,
    dome: Dome,
    o_pixels: Vec<u32>,
}

impl Bundle {
    /// Open and validate `path`: sizes, magic, version, both checksums, the dome and the class map.
    ///
    /// # Errors
    /// [`BundleError`] naming the file and what is wrong.
    pub fn open(path: &Path) -> Result<Self, BundleError> {
        let _span = tracing::info_span!("open_bundle", path = %path.display()).entered();
        let p = || path.to_path_buf();
        let io = |source| BundleError::Io { path: p(), source };
        let file = std::fs::File::open(path).map_err(io)?;
        let len = file.metadata().map_err(io)?.len();
        // SAFETY: the mapping is read-only and private to this process. relight never writes bundles in
        // place (the writer renames a new file over the old), so the bytes do not change under us unless
        // another program truncates or rewrites the file while it is open, which is outside our control
        // as for any mmap reader; every access below is bounds-checked against `len`.
        let map = unsafe { Mmap::map(&file) }.map_err(io)?;
        let header = Header::parse(&map, len, path)?;
        let crc = crc32fast::hash(&map[HEADER_BYTES..]);
        if crc != header.payload_crc {
            return Err(BundleError::PayloadChecksum {
                path: p(),
                expected: header.payload_crc,
                actual: crc,
            });
        }
        let layout = header.layout();
        let bad = |why: String| BundleError::Inconsistent { path: p(), why };
        let meta: Meta = serde_json::from_slice(&map[layout.meta.clone()])
            .map_err(|e| bad(format!("metadata: {e}")))?;
        let dome = Dome::new(meta.dome).map_err(|e| bad(e.to_string()))?;
        let rings: Vec<u32> = dome.partition().rings().iter().map(|r| r.count).collect();
        if dome.len() != header.cells as usize || rings != meta.rings {
            return Err(bad(format!(
                "dome in metadata has {} cells in rings {:?}, header says {} cells and rings {:?}",
                dome.len(),
                rings,
                header.cells,
                meta.rings
            )));
        }
        let class_map = &map[layout.class_map.clone()];
        let mut objects = Vec::new();
        let mut influence = Vec::new();
        for (i, &c) in class_map.iter().enumerate() {
            match c {
                x if x == PixelClass::Outside as u8 => {}
                x if x == PixelClass::Influence as u8 => influence.push(i as u32),
                x if x == PixelClass::Object as u8 => objects.push(i as u32),
                other => {
                    return Err(bad(format!(
                        "class map holds {other} at pixel {i}, expected 0, 1 or 2"
                    )));
                }
            }
        }
        if objects.len() != header.object_pixels as usize
            || influence.len() != header.influence_pixels as usize
        {
            return Err(bad(format!(
                "class map has {} object and {} influence pixels, header says {} and {}",
                objects.len(),
                influence.len(),
                header.object_pixels,
                header.influence_pixels
            )));
        }
        objects.extend(influence);
        let b = Self {
            path: p(),
            map,
            header,
            layout,
            meta,
            dome,
            o_pixels: objects,
        };
        // Check once that every typed view is aligned, so accessors cannot fail later.
        b.floats(b.layout.albedo.clone())?;
        b.floats(b.layout.o_scales.clone())?;
        b.floats(b.layout.s_scales.clone())?;
        if b.header.precision == Precision::F16 {
            b.halves(b.layout.o_planes.clone())?;
        }
        Ok(b)
    }

    fn floats(&self, r: Range<usize>) -> Result<&[f32], BundleError> {
        bytemuck::try_cast_slice(&self.map[r]).map_err(|e| BundleError::Inconsistent {
            path: self.path.clone(),
            why: format!("misaligned section: {e}"),
        })
    }

    fn halves(&self, r: Range<usize>) -> Result<&[f16], BundleError> {
        bytemuck::try_cast_slice(&self.map[r]).map_err(|e| BundleError::Inconsistent {
            path: self.path.clone(),
            why: format!("misaligned section: {e}"),
        })
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The header.
    pub fn header(&self) -> &Header {
        &self.header
    }

    /// The metadata.
    pub fn meta(&self) -> &Meta {
        &self.meta
    }

    /// The dome the frames belong to.
    pub fn dome(&self) -> &Dome {
        &self.dome
    }

    /// Size of the file, bytes.
    pub fn bytes(&self) -> u64 {
        self.map.len() as u64
    }

    /// Pixel indices of the O set (object pixels first, then influence pixels, each in row order).
    pub fn o_pixels(&self) -> &[u32] {
        &self.o_pixels
    }

    /// Pixel indices of the S set (the influence pixels).
    pub fn s_pixels(&self) -> &[u32] {
        &self.o_pixels[self.header.object_pixels as usize..]
    }

    /// Number of object pixels (the first entries of [`Self::o_pixels`]).
    pub fn object_pixels(&self) -> usize {
        self.header.object_pixels as usize
    }

    /// The class map, one [`PixelClass`] byte per pixel, row-major.
    pub fn class_map(&self) -> &[u8] {
        &self.map[self.layout.class_map.clone()]
    }

    /// Linear albedo of O-set pixel `k`.
    pub fn albedo(&self, k: usize) -> [f32; 3] {
        let a = self.floats(self.layout.albedo.clone()).unwrap_or(&[]);
        [a[3 * k], a[3 * k + 1], a[3 * k + 2]]
    }

    /// Pixel range of tile `t` in a set of `pixels` pixels.
    pub fn tile_range(&self, t: usize, pixels: usize) -> Range<usize> {
        let size = self.header.tile_pixels as usize;
        (t * size).min(pixels)..((t + 1) * size).min(pixels)
    }

    /// Number of tiles of the O set.
    pub fn o_tiles(&self) -> usize {
        self.header.tiles(self.o_pixels.len())
    }

    /// Number of tiles of the S set.
    pub fn s_tiles(&self) -> usize {
        self.header.tiles(self.s_pixels().len())
    }

    fn plane(
        &self,
        planes: &Range<usize>,
        scales: &Range<usize>,
        pixels: usize,
        t: usize,
        cell: usize,
    ) -> Plane<'_> {
        let cells = self.header.cells as usize;
        let r = self.tile_range(t, pixels);
        let b = self.header.precision.bytes();
        // Tile t starts after t full tiles of `cells` planes each.
        let start = planes.start + (r.start * cells + cell * r.len()) * b;
        let bytes = start..start + r.len() * b;
        let scale = self.floats(scales.clone()).unwrap_or(&[])[t * cells + cell];
        match self.header.precision {
            Precision::F16 => Plane::F16(bytemuck::cast_slice(&self.map[bytes]), scale),
            Precision::F32 => Plane::F32(bytemuck::cast_slice(&self.map[bytes]), scale),
        }
    }

    /// `T°` of `cell` over O-set tile `t`.
    ///
    /// # Panics
    /// If `t` or `cell` is out of range.
    pub fn o_plane(&self, t: usize, cell: usize) -> Plane<'_> {
        assert!(t < self.o_tiles() && cell < self.header.cells as usize);
        self.plane(
            &self.layout.o_planes,
            &self.layout.o_scales,
            self.o_pixels.len(),
            t,
            cell,
        )
    }

    /// `Tˢ` of `cell` over S-set tile `t`.
    ///
    /// # Panics
    /// If `t` or `cell` is out of range.
    pub fn s_plane(&self, t: usize, cell: usize) -> Plane<'_> {
        assert!(t < self.s_tiles() && cell < self.header.cells as usize);
        self.plane(
            &self.layout.s_planes,
            &self.layout.s_scales,
            self.s_pixels().len(),
            t,
            cell,
        )
    }
}
