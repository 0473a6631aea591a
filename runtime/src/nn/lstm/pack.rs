//! A packed copy of an LSTM's weights for the forward products ([`LstmPack`]).

use super::Lstm;
pub use crate::nn::kernel::PackRow;
use crate::nn::kernel::{LOCK_STEP, PACK, gemv_acc_packed};

/// A packed copy of an `NI → NH` cell's weights, `[w_ih; w_hh]` in blocks of [`PACK`]
/// outputs (the layout of [`crate::nn::kernel::gemv_acc_packed`]), [`pack_rows`]`(NI, NH)`
/// rows long. Written by [`Lstm::pack_into`] into a buffer the caller owns (a `Vec` on a host,
/// a `static` elsewhere), attached with [`Lstm::with_pack`]; the cell's forward products then
/// stream it in order instead of reading rows 2 KiB apart. Every bit stays the same.
pub type LstmPack = [PackRow];

/// Rows of an `NI → NH` cell's packed copy: `(NI + NH) · 4·NH / PACK` (its size is the
/// weights', 270 KB at NI = 4, NH = 128).
pub const fn pack_rows(ni: usize, nh: usize) -> usize {
    (ni + nh) * (4 * nh / PACK)
}

/// Why [`Lstm::pack_into`] or [`Lstm::with_pack`] refused a buffer.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum PackError {
    /// `4·NH` is not a multiple of [`PACK`], or the buffer is not [`pack_rows`] long.
    Shape,
    /// The copy's weight from input `row` (the `x` inputs, then the `h` ones) to
    /// pre-activation `col` is not the bits of the cell's.
    Mismatch {
        /// Input index, `NI` and up for `h`.
        row: usize,
        /// Pre-activation index `gate·NH + j`.
        col: usize,
    },
}

impl core::fmt::Display for PackError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            PackError::Shape => f.write_str("packed LSTM weights: wrong length for this cell"),
            PackError::Mismatch { row, col } => write!(
                f,
                "packed LSTM weights differ from the cell's at input {row}, output {col}"
            ),
        }
    }
}

impl core::error::Error for PackError {}

/// The products of a packed copy for `B` samples.
type Product<const B: usize, const NI: usize, const NH: usize> =
    fn(&mut [&mut [f32]; B], &[PackRow], &[&[f32; NI]; B], &[&[f32; NH]; B]);

/// An attached [`LstmPack`], the weights it was checked against, and the products that read
/// it. They are reached through these pointers, set only by [`Lstm::with_pack`], so an image
/// that never attaches a copy links none of their code.
#[derive(Clone, Copy, Debug)]
pub(super) struct Packed<'a, const NI: usize, const NH: usize> {
    of_ih: &'a [[[f32; NH]; 4]; NI],
    of_hh: &'a [[[f32; NH]; 4]; NH],
    pub(super) rows: &'a LstmPack,
    pub(super) one: Product<1, NI, NH>,
    pub(super) many: Product<LOCK_STEP, NI, NH>,
}

impl<'a, const NI: usize, const NH: usize> Lstm<'a, NI, NH> {
    /// The weight from input `row` (`x`, then `h`) to pre-activation `col`.
    #[inline]
    fn weight(&self, row: usize, col: usize) -> f32 {
        let w = match row.checked_sub(NI) {
            None => self.w_ih.get(row).map(|r| r.as_flattened()),
            Some(k) => self.w_hh.get(k).map(|r| r.as_flattened()),
        };
        w.and_then(|r| r.get(col)).copied().unwrap_or(f32::NAN)
    }

    /// The (block, row) order of a packed copy: `(index in the copy, row, first column)`.
    fn pack_order() -> impl Iterator<Item = (usize, usize, usize)> {
        (0..4 * NH / PACK).flat_map(|q| (0..NI + NH).map(move |r| (q * (NI + NH) + r, r, q * PACK)))
    }

    /// [`PackError::Shape`] unless `4·NH` is whole blocks of [`PACK`] and `len` is
    /// [`pack_rows`]`(NI, NH)`.
    fn check_len(len: usize) -> Result<(), PackError> {
        if (4 * NH).is_multiple_of(PACK) && len == pack_rows(NI, NH) {
            Ok(())
        } else {
            Err(PackError::Shape)
        }
    }

    /// Writes this cell's packed copy ([`LstmPack`]) into `out`, which must be
    /// [`pack_rows`]`(NI, NH)` rows long.
    pub fn pack_into(&self, out: &mut LstmPack) -> Result<(), PackError> {
        Self::check_len(out.len())?;
        for (at, row, c0) in Self::pack_order() {
            if let Some(o) = out.get_mut(at) {
                *o = PackRow(core::array::from_fn(|l| self.weight(row, c0 + l)));
            }
        }
        Ok(())
    }

    /// The cell with `rows`, checked bit for bit to be its packed copy
    /// ([`Lstm::pack_into`]), for its forward products ([`Lstm::gates`], [`Lstm::gates_many`]
    /// and every step built on them). Results keep their bits. The copy stays tied to these
    /// `w_ih` and `w_hh`: if either field is later pointed at other weights, the products go
    /// back to reading the fields.
    pub fn with_pack(self, rows: &'a LstmPack) -> Result<Self, PackError> {
        Self::check_len(rows.len())?;
        for (at, row, c0) in Self::pack_order() {
            let Some(r) = rows.get(at) else {
                return Err(PackError::Shape);
            };
            for (l, v) in r.0.iter().enumerate() {
                if v.to_bits() != self.weight(row, c0 + l).to_bits() {
                    return Err(PackError::Mismatch { row, col: c0 + l });
                }
            }
        }
        Ok(Lstm {
            pack: Some(Packed {
                of_ih: self.w_ih,
                of_hh: self.w_hh,
                rows,
                one: gemv_acc_packed::<1, NI, NH>,
                many: gemv_acc_packed::<LOCK_STEP, NI, NH>,
            }),
            ..self
        })
    }

    /// Whether a packed copy of the current weights is attached.
    pub fn has_pack(&self) -> bool {
        self.packed().is_some()
    }

    /// The attached copy, if it is still of the current weights.
    #[inline]
    pub(super) fn packed(&self) -> Option<&Packed<'a, NI, NH>> {
        self.pack
            .as_ref()
            .filter(|p| core::ptr::eq(p.of_ih, self.w_ih) && core::ptr::eq(p.of_hh, self.w_hh))
    }
}
