//! Encoding planes: one tile's values of every cell → plane-table entries and dense values.
//! The bake calls it block by block, so no full set of frames is ever held in memory.

use half::f16;
use serde::{Deserialize, Serialize};

/// Storage precision of the reference frames.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Precision {
    /// IEEE half floats with a scale per (tile, cell), so small values stay in f16's normal range.
    #[default]
    F16,
    /// IEEE single floats.
    F32,
}

/// In f16 bundles the largest value of each (tile, cell) is stored as this (2¹⁴, well below f16's
/// maximum of 65504); the smallest normal f16 (6.1e-5) then stands for 3.7e-9 of the tile's largest
/// value, so nothing that matters is subnormal.
pub const F16_TARGET: f32 = 16384.0;

/// How one (tile, cell) plane is stored.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PlaneKind {
    /// Every value is zero: nothing stored, nothing blended.
    Zero,
    /// Every value is the same: only the value is stored, and the blend adds it once per tile.
    Constant,
    /// Values stored, times a scale.
    Dense,
}

impl PlaneKind {
    /// Code in the plane table.
    pub fn code(self) -> u32 {
        match self {
            PlaneKind::Zero => 0,
            PlaneKind::Constant => 1,
            PlaneKind::Dense => 2,
        }
    }
}

/// One plane-table entry.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlaneEntry {
    /// How the plane is stored.
    pub kind: PlaneKind,
    /// The scale of dense values, or the value of a constant plane.
    pub scale: f32,
    /// First dense value, counted in values from the start of the set's value section.
    pub offset: u64,
}

/// A plane set being encoded: entries tile-major then cell-major, and the dense values' bytes.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct EncodedSet {
    /// Plane-table entries.
    pub entries: Vec<PlaneEntry>,
    /// Dense values, little-endian f16 or f32.
    pub data: Vec<u8>,
    /// Dense values stored.
    pub values: u64,
}

impl EncodedSet {
    /// Encode one tile: `values` holds `cells` values per pixel, pixel-major, for the tile's pixels
    /// in storage order. With `channels > 1` planes come in groups of `channels` per source, and a
    /// dense plane bit-identical to the previous plane of its group shares that plane's stored
    /// values (its entry points at them): the three planes of white direct light in an RGB bundle
    /// are stored once.
    pub fn push_tile(
        &mut self,
        values: &[f32],
        cells: usize,
        channels: usize,
        precision: Precision,
    ) {
        let pixels = values.len() / cells.max(1);
        // Columns are gathered a block of COLUMNS cells at a time (one pass over the tile's rows
        // per block, each row's run of the block's values contiguous), not one strided pass per
        // cell: at 6500 cells a row is 26 KB apart from the next.
        const COLUMNS: usize = 64;
        let mut block = vec![0.0f32; COLUMNS * pixels];
        let mut column = Vec::with_capacity(pixels);
        let mut previous: Vec<f32> = Vec::with_capacity(if channels > 1 { pixels } else { 0 });
        let channels = channels.max(1);
        for i in 0..cells {
            let (b0, j) = (i - i % COLUMNS, i % COLUMNS);
            if j == 0 {
                let width = COLUMNS.min(cells - b0);
                for k in 0..pixels {
                    let row = &values[k * cells + b0..k * cells + b0 + width];
                    for (c, &v) in row.iter().enumerate() {
                        block[c * pixels + k] = v;
                    }
                }
            }
            column.clear();
            column.extend_from_slice(&block[j * pixels..(j + 1) * pixels]);
            if channels > 1 {
                let same = i % channels != 0
                    && previous.len() == column.len()
                    && previous
                        .iter()
                        .zip(&column)
                        .all(|(a, b)| a.to_bits() == b.to_bits());
                if same {
                    let e = *self.entries.last().expect("the group's previous plane");
                    self.entries.push(e);
                    continue;
                }
                previous.clear();
                previous.extend_from_slice(&column);
            }
            let first = column[0];
            if column.iter().all(|v| v.to_bits() == first.to_bits()) {
                let kind = if first == 0.0 {
                    PlaneKind::Zero
                } else {
                    PlaneKind::Constant
                };
                self.entries.push(PlaneEntry {
                    kind,
                    scale: if first == 0.0 { 0.0 } else { first },
                    offset: 0,
                });
                continue;
            }
            let scale = match precision {
                Precision::F32 => 1.0,
                Precision::F16 => column.iter().fold(0.0f32, |m, v| m.max(v.abs())) / F16_TARGET,
            };
            self.entries.push(PlaneEntry {
                kind: PlaneKind::Dense,
                scale,
                offset: self.values,
            });
            self.values += column.len() as u64;
            match precision {
                Precision::F32 => column
                    .iter()
                    .for_each(|v| self.data.extend_from_slice(&v.to_le_bytes())),
                Precision::F16 => {
                    let inv = 1.0 / scale;
                    column.iter().for_each(|v| {
                        self.data
                            .extend_from_slice(&f16::from_f32(v * inv).to_le_bytes())
                    });
                }
            }
        }
    }

    /// Append another set's tiles after this one's (offsets shifted).
    pub fn append(&mut self, other: EncodedSet) {
        let base = self.values;
        self.entries.extend(other.entries.into_iter().map(|mut e| {
            if e.kind == PlaneKind::Dense {
                e.offset += base;
            }
            e
        }));
        self.data.extend_from_slice(&other.data);
        self.values += other.values;
    }

    /// The plane table's bytes (16 per entry: kind u32, scale f32, offset u64).
    pub fn table_bytes(&self) -> Vec<u8> {
        let mut b = Vec::with_capacity(self.entries.len() * 16);
        for e in &self.entries {
            b.extend_from_slice(&e.kind.code().to_le_bytes());
            b.extend_from_slice(&e.scale.to_le_bytes());
            b.extend_from_slice(&e.offset.to_le_bytes());
        }
        b
    }
}
