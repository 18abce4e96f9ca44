//! Opening a bundle: memory-map, validate everything, then hand out planes without copying.

use super::header::{HEADER_BYTES, Header, Layout, PLANE_ENTRY_BYTES};
use super::region::{Region, SetLayout};
use super::{BundleError, Meta};
use super::{PixelClass, Precision};
use crate::dome::{Dome, NestedDome};
use glam::Vec3;
use half::f16;
use memmap2::Mmap;
use rayon::prelude::*;
use std::path::{Path, PathBuf};

/// The three plane sets of a bundle.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlaneSet {
    /// `T°` on object pixels.
    Object = 0,
    /// `Tˢ` on influence pixels (the real scene, without the object).
    Unshadowed = 1,
    /// `D = Tˢ − T°` on influence pixels (the light the object takes away).
    Shadow = 2,
}

/// Where one stored plane lives, for a reader of the value sections themselves (the GPU upload):
/// [`Bundle::values`] from `offset` (in values), one value per pixel of the tile.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PlaneRef {
    /// All zero.
    Zero,
    /// All the same value.
    Constant(f32),
    /// Values (of the bundle's precision) times `scale`.
    Dense {
        /// First value, counted in values from the start of the set's section.
        offset: usize,
        /// Their scale.
        scale: f32,
    },
}

/// One stored plane: the values of one cell over one tile's pixels, as transport.
#[derive(Debug, Clone, Copy)]
pub enum Plane<'a> {
    /// All zero.
    Zero,
    /// All the same value.
    Constant(f32),
    /// Half floats times a scale.
    F16(&'a [f16], f32),
    /// Single floats times a scale.
    F32(&'a [f32], f32),
}

impl Plane<'_> {
    /// Value `k` of the plane as transport (scale applied).
    pub fn get(&self, k: usize) -> f32 {
        match self {
            Plane::Zero => 0.0,
            Plane::Constant(c) => *c,
            Plane::F16(v, s) => v[k].to_f32() * s,
            Plane::F32(v, s) => v[k] * s,
        }
    }

    /// Bytes a blend reads for this plane.
    pub fn bytes(&self) -> usize {
        match self {
            Plane::Zero | Plane::Constant(_) => 0,
            Plane::F16(v, _) => v.len() * 2,
            Plane::F32(v, _) => v.len() * 4,
        }
    }
}

#[derive(Debug, Clone, Copy)]
struct Entry {
    kind: u32,
    scale: f32,
    offset: usize,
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
    nested: Option<NestedDome>,
    region: Region,
    entries: [Vec<Entry>; 3],
    /// Per set, the cells whose plane is not zero in each tile: `cells[offsets[t]..offsets[t+1]]`,
    /// increasing. Lets a blend skip zero planes without looking at them.
    nonzero: [(Vec<u32>, Vec<u32>); 3],
    /// Data derived from the bundle by its first user ([`Bundle::derived`]).
    derived: std::sync::OnceLock<Box<dyn std::any::Any + Send + Sync>>,
}

/// Source weights and kept sources → the weights and kept planes of RGB transport (three planes
/// per source, channel-minor; see [`Bundle::plane_weights`]).
pub fn rgb_plane_weights(r: &[Vec3], kept: &[u32]) -> (Vec<Vec3>, Vec<u32>) {
    let axes = [Vec3::X, Vec3::Y, Vec3::Z];
    let weights = r
        .iter()
        .flat_map(|w| axes.iter().map(move |a| *w * *a))
        .collect();
    let planes = kept
        .iter()
        .flat_map(|&i| (0..3).map(move |c| 3 * i + c))
        .collect();
    (weights, planes)
}

impl Bundle {
    /// Open and validate `path`: sizes, magic, version, both checksums, the dome, the class map and
    /// every plane-table entry.
    ///
    /// # Errors
    /// [`BundleError`] naming the file and what is wrong.
    pub fn open(path: &Path) -> Result<Self, BundleError> {
        let _span = tracing::info_span!("open_bundle", path = %path.display()).entered();
        let p = || path.to_path_buf();
        let io = |source| BundleError::Io { path: p(), source };
        let file = std::fs::File::open(path).map_err(io)?;
        let len = file.metadata().map_err(io)?.len();
        if len == 0 {
            return Err(BundleError::Truncated {
                path: p(),
                expected: HEADER_BYTES as u64,
                actual: 0,
            });
        }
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
        let bad = |why: String| BundleError::Inconsistent { path: p(), why };
        let meta: Meta =
            serde_json::from_slice(&map[HEADER_BYTES..HEADER_BYTES + header.meta_len as usize])
                .map_err(|e| bad(format!("metadata: {e}")))?;
        // Compare the counts before building anything: a damaged count must not build a huge dome.
        let bounce_count = check_counts(&meta, &header).map_err(bad)?;
        let dome = Dome::new(meta.dome).map_err(|e| bad(e.to_string()))?;
        let rings: Vec<u32> = dome.partition().rings().iter().map(|r| r.count).collect();
        let nested = nested_dome(&meta).map_err(bad)?;
        let sources =
            dome.len() + nested.as_ref().map_or(0, |n| n.fine().len()) + bounce_count as usize;
        if sources * meta.channels as usize != header.cells as usize || rings != meta.rings {
            return Err(bad(format!(
                "dome in metadata has {} sources in rings {:?}, header says {} and rings {:?}",
                sources, rings, header.cells, meta.rings
            )));
        }
        let class_map = &map[header.class_map_range()];
        if let Some((i, &c)) = class_map
            .iter()
            .enumerate()
            .find(|(_, c)| **c > PixelClass::Object as u8)
        {
            return Err(bad(format!(
                "class map holds {c} at pixel {i}, expected 0, 1 or 2"
            )));
        }
        let region = Region::from_class_map(
            class_map,
            header.width,
            header.height,
            (header.block_width, header.block_height),
        );
        if region.object.len() != header.object_pixels as usize
            || region.influence.len() != header.influence_pixels as usize
        {
            return Err(bad(format!(
                "class map has {} object and {} influence pixels, header says {} and {}",
                region.object.len(),
                region.influence.len(),
                header.object_pixels,
                header.influence_pixels
            )));
        }
        let layout = header.layout(region.object.tiles.len(), region.influence.tiles.len());
        if layout.values[2].end as u64 != len {
            return Err(BundleError::Truncated {
                path: p(),
                expected: layout.values[2].end as u64,
                actual: len,
            });
        }
        let mut b = Self {
            path: p(),
            map,
            header,
            layout,
            meta,
            dome,
            nested,
            region,
            entries: [Vec::new(), Vec::new(), Vec::new()],
            nonzero: Default::default(),
            derived: std::sync::OnceLock::new(),
        };
        b.entries = b.read_entries()?;
        b.check_values()?;
        b.index_nonzero();
        Ok(b)
    }

    /// Per plane set and tile, the planes that are not zero (what the blend visits).
    fn index_nonzero(&mut self) {
        let cells = self.header.cells as usize;
        for set in 0..3 {
            let (mut ids, mut offsets) = (Vec::new(), vec![0u32]);
            for tile in self.entries[set].chunks(cells) {
                ids.extend(
                    tile.iter()
                        .enumerate()
                        .filter(|(_, e)| e.kind != 0)
                        .map(|(i, _)| i as u32),
                );
                offsets.push(ids.len() as u32);
            }
            self.nonzero[set] = (ids, offsets);
        }
    }

    /// Parse and check the plane table: known kinds, finite scales, dense planes inside their section.
    fn read_entries(&self) -> Result<[Vec<Entry>; 3], BundleError> {
        let cells = self.header.cells as usize;
        let table = &self.map[self.layout.planes.clone()];
        let mut at = 0;
        let mut out: [Vec<Entry>; 3] = Default::default();
        for set in [PlaneSet::Object, PlaneSet::Unshadowed, PlaneSet::Shadow] {
            let layout = self.set_layout(set);
            let stored = self.header.stored_values[set as usize] as usize;
            for (t, tile) in layout.tiles.iter().enumerate() {
                for i in 0..cells {
                    let e = &table[at..at + PLANE_ENTRY_BYTES];
                    at += PLANE_ENTRY_BYTES;
                    let kind = u32::from_le_bytes([e[0], e[1], e[2], e[3]]);
                    let scale = f32::from_le_bytes([e[4], e[5], e[6], e[7]]);
                    let mut o = [0u8; 8];
                    o.copy_from_slice(&e[8..16]);
                    let offset = u64::from_le_bytes(o);
                    let bad = |why: &str| BundleError::Inconsistent {
                        path: self.path.clone(),
                        why: format!("plane {set:?} tile {t} cell {i}: {why}"),
                    };
                    if kind > 2 {
                        return Err(bad(&format!("kind {kind}, expected 0, 1 or 2")));
                    }
                    if !scale.is_finite() {
                        return Err(bad("scale is not finite"));
                    }
                    if kind == 2 && offset.saturating_add(tile.len() as u64) > stored as u64 {
                        return Err(bad("dense values run past the end of their section"));
                    }
                    out[set as usize].push(Entry {
                        kind,
                        scale,
                        offset: offset as usize,
                    });
                }
            }
        }
        Ok(out)
    }

    /// Check every stored value: finite everywhere, and not negative where light cannot be (`T°`,
    /// `Tˢ`, albedo). `D` may be negative: an object that brightens the floor (interreflection)
    /// gives `Tˢ < T°`; so may a bounce basis frame ([`Bundle::bounce_basis`]), a combination of
    /// frames with coefficients of either sign. A CRC-valid file can still hold such values (a
    /// buggy writer, a hand edit), and one NaN in a plane would reach every pixel it touches.
    fn check_values(&self) -> Result<(), BundleError> {
        let bad = |why: String| BundleError::Inconsistent {
            path: self.path.clone(),
            why,
        };
        for set in [PlaneSet::Object, PlaneSet::Unshadowed, PlaneSet::Shadow] {
            let tiles = self.set_layout(set).tiles.len();
            // Tiles in parallel; the first bad tile in order, so the message is the same every run.
            if let Some((t, cell, k, v)) = (0..tiles)
                .into_par_iter()
                .find_map_first(|t| self.first_bad_value(set, t))
            {
                return Err(bad(format!(
                    "plane set {set:?} tile {t} plane {cell} (source {}) value {k} is {v}, \
                     expected a finite{} number",
                    cell / self.channels(),
                    if set == PlaneSet::Shadow {
                        ""
                    } else {
                        ", non-negative"
                    }
                )));
            }
        }
        let pixels = self.region.object.len() + self.region.influence.len();
        for k in 0..pixels {
            let influence = k >= self.region.object.len();
            let at = if influence {
                k - self.region.object.len()
            } else {
                k
            };
            let a = self.albedo(influence, at);
            if !a.iter().all(|v| v.is_finite() && *v >= 0.0) {
                return Err(bad(format!(
                    "albedo of stored pixel {k} is {a:?}, expected finite, non-negative values"
                )));
            }
        }
        Ok(())
    }

    /// The first value of tile `t` of `set` that [`Self::check_values`] refuses, as (tile, source,
    /// index, value). An f16 plane is screened on its bits (all-ones exponent: not finite; a sign
    /// that makes the product with its scale negative), and only a plane the screen flags is
    /// decoded: the screen flags every bad value, so the result is exact.
    fn first_bad_value(&self, set: PlaneSet, t: usize) -> Option<(usize, usize, usize, f32)> {
        // The first plane of a bounce basis's frames, which may be negative.
        let basis_planes = self
            .bounce_basis()
            .and(self.bounce_sources())
            .map_or(usize::MAX, |r| r.start * self.channels());
        (0..self.header.cells as usize).find_map(|cell| {
            let signed = set == PlaneSet::Shadow || cell >= basis_planes;
            let bad = |v: f32| !v.is_finite() || (!signed && v < 0.0);
            let found = match self.plane(set, t, cell) {
                Plane::Zero => None,
                Plane::Constant(c) => bad(c).then_some((0, c)),
                Plane::F16(v, sc) => {
                    let bits: &[u16] = bytemuck::cast_slice(v);
                    let negative_scale = sc < 0.0;
                    let flagged = |b: u16| {
                        (b & 0x7c00) == 0x7c00
                            || (!signed
                                && (b & 0x7fff) != 0
                                && ((b & 0x8000) != 0) != negative_scale)
                    };
                    // f16's largest finite value times the scale must stay finite too.
                    let screened =
                        (sc.abs() * 65504.0).is_finite() && !bits.iter().any(|&b| flagged(b));
                    if screened {
                        None
                    } else {
                        v.iter()
                            .map(|x| x.to_f32() * sc)
                            .enumerate()
                            .find(|(_, x)| bad(*x))
                    }
                }
                Plane::F32(v, sc) => v.iter().map(|x| x * sc).enumerate().find(|(_, x)| bad(*x)),
            };
            found.map(|(k, v)| (t, cell, k, v))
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

    /// The dome the frames belong to (the coarse level of a nested bundle).
    pub fn dome(&self) -> &Dome {
        &self.dome
    }

    /// The nested dome of a bundle with a fine level.
    pub fn nested(&self) -> Option<&NestedDome> {
        self.nested.as_ref()
    }

    /// The sources holding a nested bundle's bounced light, after the fine cells: one per coarse
    /// cell (see [`super::NestedMeta::bounce`]), or the frames of their basis
    /// ([`Bundle::bounce_basis`]); `None` for a bundle without them.
    pub fn bounce_sources(&self) -> Option<std::ops::Range<usize>> {
        let nd = self.nested.as_ref()?;
        let meta = self.meta.nested.as_ref()?;
        meta.bounce.then(|| {
            let start = nd.coarse().len() + nd.fine().len();
            let count = meta
                .basis
                .as_ref()
                .map_or(nd.coarse().len(), |b| b.rank as usize);
            start..start + count
        })
    }

    /// The low-rank basis that replaced a nested bundle's bounce sources (`[bake]
    /// bounce_basis`): their weights are mixed from the coarse cells' ([`super::BounceBasis::mix`]).
    pub fn bounce_basis(&self) -> Option<&super::BounceBasis> {
        self.meta.nested.as_ref()?.basis.as_ref()
    }

    /// Number of sources (light weights a blend takes): the dome's cells, plus the fine cells of a
    /// nested bundle (coarse first, then fine, then any [`Bundle::bounce_sources`]).
    pub fn sources(&self) -> usize {
        self.header.cells as usize / self.meta.channels as usize
    }

    /// Planes per source: 1 (scalar transport) or 3 (RGB transport; see [`Meta::channels`]).
    pub fn channels(&self) -> usize {
        self.meta.channels as usize
    }

    /// Planes per tile of a set: [`Bundle::sources`] × [`Bundle::channels`]. [`Bundle::plane`]
    /// and [`Bundle::nonzero_cells`] count in planes.
    pub fn planes(&self) -> usize {
        self.header.cells as usize
    }

    /// Source weights and kept sources → plane weights and kept planes: with RGB transport, source
    /// `i`'s weight `r` becomes `(r.x, 0, 0)`, `(0, r.y, 0)`, `(0, 0, r.z)` on its three planes, so
    /// that a blend that multiplies every plane by a colour weight computes
    /// `Σ_i r_i,c · T_i,c` per channel. With scalar transport, `None` (use them as they are).
    pub fn plane_weights(&self, r: &[Vec3], kept: &[u32]) -> Option<(Vec<Vec3>, Vec<u32>)> {
        (self.channels() == 3).then(|| rgb_plane_weights(r, kept))
    }

    /// Size of the file, bytes.
    pub fn bytes(&self) -> u64 {
        self.map.len() as u64
    }

    /// The region and its storage order.
    pub fn region(&self) -> &Region {
        &self.region
    }

    /// The pixels and tiles a plane set covers.
    pub fn set_layout(&self, set: PlaneSet) -> &SetLayout {
        match set {
            PlaneSet::Object => &self.region.object,
            PlaneSet::Unshadowed | PlaneSet::Shadow => &self.region.influence,
        }
    }

    /// The class map, one [`PixelClass`] byte per pixel, row-major.
    pub fn class_map(&self) -> &[u8] {
        &self.map[self.layout.class_map.clone()]
    }

    /// Linear albedo of pixel `k` (storage order) of the object set, or of the influence set.
    pub fn albedo(&self, influence: bool, k: usize) -> [f32; 3] {
        let k = if influence {
            self.region.object.len() + k
        } else {
            k
        };
        let at = self.layout.albedo.start + 12 * k;
        let f = |i: usize| {
            let b = &self.map[at + 4 * i..at + 4 * i + 4];
            f32::from_le_bytes([b[0], b[1], b[2], b[3]])
        };
        [f(0), f(1), f(2)]
    }

    /// Plane `cell` (a source with scalar transport; see [`Bundle::planes`]) over tile `t` of `set`.
    ///
    /// # Panics
    /// If `t` or `cell` is out of range.
    pub fn plane(&self, set: PlaneSet, t: usize, cell: usize) -> Plane<'_> {
        let cells = self.header.cells as usize;
        assert!(cell < cells, "cell {cell} of {cells}");
        let tile = self.set_layout(set).tiles[t].clone();
        let e = self.entries[set as usize][t * cells + cell];
        match e.kind {
            0 => Plane::Zero,
            1 => Plane::Constant(e.scale),
            _ => {
                let b = self.header.precision.bytes();
                let start = self.layout.values[set as usize].start + e.offset * b;
                let bytes = &self.map[start..start + tile.len() * b];
                // Sections start on 64-byte boundaries of a page-aligned map and hold whole values,
                // so these casts are aligned (bytemuck checks it).
                match self.header.precision {
                    Precision::F16 => Plane::F16(bytemuck::cast_slice(bytes), e.scale),
                    Precision::F32 => Plane::F32(bytemuck::cast_slice(bytes), e.scale),
                }
            }
        }
    }

    /// Where plane `(set, t, cell)` is stored ([`PlaneRef`]).
    ///
    /// # Panics
    /// If `t` or `cell` is out of range.
    pub fn plane_ref(&self, set: PlaneSet, t: usize, cell: usize) -> PlaneRef {
        let cells = self.header.cells as usize;
        assert!(cell < cells, "cell {cell} of {cells}");
        let e = self.entries[set as usize][t * cells + cell];
        match e.kind {
            0 => PlaneRef::Zero,
            1 => PlaneRef::Constant(e.scale),
            _ => PlaneRef::Dense {
                offset: e.offset,
                scale: e.scale,
            },
        }
    }

    /// The stored values of `set`, as the file holds them (little-endian, of the header's
    /// precision; 64-byte aligned).
    pub fn values(&self, set: PlaneSet) -> &[u8] {
        &self.map[self.layout.values[set as usize].clone()]
    }

    /// One structure derived from this bundle and kept with it, made by `make` at the first call
    /// (the blend's blocked copy of the planes, `blend::blocked`); `None` if a structure of
    /// another type was made first.
    pub fn derived<T: std::any::Any + Send + Sync>(&self, make: impl FnOnce() -> T) -> Option<&T> {
        self.derived
            .get_or_init(|| Box::new(make()))
            .downcast_ref::<T>()
    }

    /// The structure [`Bundle::derived`] made, if it was made and is a `T`.
    pub fn derived_if_made<T: std::any::Any + Send + Sync>(&self) -> Option<&T> {
        self.derived.get()?.downcast_ref::<T>()
    }

    /// Let the kernel drop this process's pages of the value sections (`MADV_DONTNEED`): once the
    /// blend has copied the planes (`blend::blocked`) it reads its copy, and the file's pages (all
    /// read by the checks at open) would count twice in the run's memory. A later read of a plane
    /// faults its bytes back from the file.
    pub fn release_values(&self) {
        #[cfg(unix)]
        {
            const PAGE: usize = 4096;
            for r in &self.layout.values {
                let (start, end) = (r.start.next_multiple_of(PAGE), r.end / PAGE * PAGE);
                if end > start {
                    // SAFETY: the map is read-only and of a file that relight never writes in
                    // place (see `open`), so dropping its pages changes no byte a borrow can
                    // see: a read after it faults the same bytes back from the file.
                    let done = unsafe {
                        self.map.unchecked_advise_range(
                            memmap2::UncheckedAdvice::DontNeed,
                            start,
                            end - start,
                        )
                    };
                    if let Err(e) = done {
                        tracing::debug!("madvise of {}: {e}", self.path.display());
                    }
                }
            }
        }
    }

    /// Planes (cells, with scalar transport) that are not zero in tile `t` of `set`, in increasing
    /// order.
    pub fn nonzero_cells(&self, set: PlaneSet, t: usize) -> &[u32] {
        let (ids, offsets) = &self.nonzero[set as usize];
        &ids[offsets[t] as usize..offsets[t + 1] as usize]
    }

    /// Bytes stored densely for a plane set (what a blend of every cell reads).
    pub fn stored_bytes(&self, set: PlaneSet) -> u64 {
        self.header.stored_values[set as usize] * self.header.precision.bytes() as u64
    }
}

/// The planes `meta` describes against the header's count, the metadata's own consistency
/// (planes per source, bounce sources and their basis) checked first; returns the bounce sources.
fn check_counts(meta: &Meta, header: &Header) -> Result<u64, String> {
    let split = meta.nested.as_ref().map_or(0, |n| u64::from(n.split));
    if !matches!(meta.channels, 1 | 3) {
        return Err(format!(
            "metadata has {} planes per source, expected 1 or 3",
            meta.channels
        ));
    }
    let bounce = meta.nested.as_ref().is_some_and(|n| n.bounce);
    if (meta.channels == 3) != bounce && meta.nested.is_some() {
        return Err(format!(
            "metadata has {} planes per source on a nested dome {} bounce sources, expected \
             RGB transport exactly when there are bounce sources",
            meta.channels,
            if bounce { "with" } else { "without" }
        ));
    }
    let channels = u64::from(meta.channels);
    // Bounce sources: one per coarse cell, or the rank of their basis.
    let basis = meta.nested.as_ref().and_then(|n| n.basis.as_ref());
    if let Some(b) = basis {
        let n = meta.dome.cells as usize;
        let why = if !bounce {
            Some("a bounce basis without bounce sources".to_string())
        } else if b.rank == 0 || b.rank as usize > n {
            Some(format!("bounce basis of rank {}, expected 1..={n}", b.rank))
        } else if b.mix.len() != b.rank as usize * n {
            Some(format!(
                "bounce basis mix of {} values, expected rank {} x {n} coarse cells",
                b.mix.len(),
                b.rank
            ))
        } else if !b.mix.iter().all(|v| v.is_finite()) || !b.residual.is_finite() {
            Some("bounce basis with a value that is not finite".to_string())
        } else {
            None
        };
        if let Some(why) = why {
            return Err(format!("metadata has {why}"));
        }
    }
    let bounce_count = match (bounce, basis) {
        (false, _) => 0,
        (true, Some(b)) => u64::from(b.rank),
        (true, None) => u64::from(meta.dome.cells),
    };
    let described = (u64::from(meta.dome.cells) * (1 + split * split) + bounce_count) * channels;
    if described != u64::from(header.cells) {
        return Err(format!(
            "metadata describes {described} planes ({} cells{}{}), header says {}",
            meta.dome.cells,
            if split > 0 {
                format!(", fine split {split}")
            } else {
                String::new()
            },
            if channels > 1 { ", RGB transport" } else { "" },
            header.cells
        ));
    }
    Ok(bounce_count)
}

/// The nested dome `meta` describes (with its refined cells), if any.
fn nested_dome(meta: &Meta) -> Result<Option<NestedDome>, String> {
    Ok(match &meta.nested {
        Some(n) if (1..=64).contains(&n.split) => {
            let nd = NestedDome::new(meta.dome, n.split).map_err(|e| e.to_string())?;
            match &n.refined {
                None => Some(nd),
                Some(list) => {
                    let mut mask = vec![false; nd.coarse().len()];
                    for &c in list {
                        *mask.get_mut(c as usize).ok_or_else(|| {
                            format!("refined coarse cell {c}, expected < {}", nd.coarse().len())
                        })? = true;
                    }
                    Some(nd.with_refined(mask))
                }
            }
        }
        Some(n) => return Err(format!("fine split {}, expected 1..=64", n.split)),
        None => None,
    })
}
