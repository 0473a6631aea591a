//! Environment images: one channel per region, region pixels 0 and free pixels 1 (the paper's
//! convention), over the task's square world window.
//!
//! Layout: channel-major, then rows, then columns (`[channel][row][col]`, row-major). Row 0 is
//! the **top** of the window (largest `y`), column 0 its left edge (smallest `x`). Pixel
//! `(row, col)` of a `side × side` image stands for its centre
//! `(x_lo + (col + ½)·w/side, y_hi − (row + ½)·h/side)`, and is 0 when that point lies in the
//! channel's region (boundary included).

use super::region::Shape;

/// The world window an image covers (m): `x ∈ [x[0], x[1]]`, `y ∈ [y[0], y[1]]`, square.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct World {
    /// Horizontal range.
    pub x: [f64; 2],
    /// Vertical range.
    pub y: [f64; 2],
}

impl World {
    /// The centre of pixel `(row, col)` of a `side × side` image.
    pub fn pixel_centre(&self, side: usize, row: usize, col: usize) -> [f64; 2] {
        let s = side as f64;
        [
            self.x[0] + (col as f64 + 0.5) * (self.x[1] - self.x[0]) / s,
            self.y[1] - (row as f64 + 0.5) * (self.y[1] - self.y[0]) / s,
        ]
    }

    /// The pixel `(row, col)` whose cell holds the point `p`, if it is inside the window.
    pub fn pixel_of(&self, side: usize, p: [f64; 2]) -> Option<(usize, usize)> {
        let s = side as f64;
        let c = ((p[0] - self.x[0]) / (self.x[1] - self.x[0]) * s).floor();
        let r = ((self.y[1] - p[1]) / (self.y[1] - self.y[0]) * s).floor();
        if c >= 0.0 && r >= 0.0 && c < s && r < s {
            Some((r as usize, c as usize))
        } else {
            None
        }
    }
}

/// A rendered environment image, `channels × side × side` bytes (see the module docs).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct EnvImage {
    /// Number of channels.
    pub channels: usize,
    /// Pixels per side.
    pub side: usize,
    /// `data[(c · side + row) · side + col]`.
    pub data: Vec<u8>,
}

impl EnvImage {
    /// Pixel `(c, row, col)`.
    pub fn get(&self, c: usize, row: usize, col: usize) -> Option<u8> {
        if c >= self.channels || row >= self.side || col >= self.side {
            return None;
        }
        self.data
            .get((c * self.side + row) * self.side + col)
            .copied()
    }

    /// The image as the nested array the runtime's CNN encoder takes
    /// (`&[[[u8; S]; S]; C]`); `None` if `C`, `S` are not this image's shape. Built one channel
    /// at a time on the heap (no `C·S²`-byte stack temporary).
    pub fn to_array<const C: usize, const S: usize>(&self) -> Option<Box<[[[u8; S]; S]; C]>> {
        if C != self.channels || S != self.side {
            return None;
        }
        let chans: Vec<[[u8; S]; S]> = self
            .data
            .chunks_exact(S * S)
            .map(|ch| {
                let mut a = [[1u8; S]; S];
                for (row, src) in a.iter_mut().zip(ch.chunks_exact(S)) {
                    row.copy_from_slice(src);
                }
                a
            })
            .collect();
        chans.into_boxed_slice().try_into().ok()
    }
}

/// `data` (channel-major, `C · S · S` samples) converted by `f` into the boxed `f32` planes the
/// runtime's CNN encoder takes as input; `None` if the length is not `C · S · S`.
pub fn planes<T: Copy, const C: usize, const S: usize>(
    data: &[T],
    f: impl Fn(T) -> f32,
) -> Option<Box<[[[f32; S]; S]; C]>> {
    if data.len() != C * S * S {
        return None;
    }
    let mut p: Box<[[[f32; S]; S]; C]> = vec![[[0.0f32; S]; S]; C]
        .into_boxed_slice()
        .try_into()
        .ok()?;
    for (o, &v) in p.as_flattened_mut().as_flattened_mut().iter_mut().zip(data) {
        *o = f(v);
    }
    Some(p)
}

/// Renders one channel per entry of `regions` into `out` (`regions.len() · side²` bytes).
pub(crate) fn render_into(world: &World, regions: &[Shape], side: usize, out: &mut [u8]) {
    for (shape, chan) in regions.iter().zip(out.chunks_exact_mut(side * side)) {
        for (row, line) in chan.chunks_exact_mut(side).enumerate() {
            for (col, px) in line.iter_mut().enumerate() {
                let p = world.pixel_centre(side, row, col);
                *px = if shape.contains(p) { 0 } else { 1 };
            }
        }
    }
}
