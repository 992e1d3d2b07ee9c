//! Opening and closing of a blob mask with a (2k + 1)² square, as min and max filters
//! separated into a pass along the rows and one along the columns: the same masks as
//! imageproc's `open_mut` / `close_mut` with `Norm::LInf` (which run four distance
//! transforms a call), at a fraction of the cost. Pixels outside the mask are left out of
//! every square, as there (an edge neither erodes nor grows a blob).

/// Masks of `w × h` bytes (0 background, anything else foreground) and the scratch rows
/// of their filters.
#[derive(Debug, Clone, Default)]
pub(super) struct Morphology {
    tmp: Vec<u8>,
}

impl Morphology {
    /// Erosion, then dilation (removes specks smaller than the square).
    pub(super) fn open(&mut self, mask: &mut [u8], w: usize, h: usize, k: usize) {
        self.filter(mask, w, h, k, false);
        self.filter(mask, w, h, k, true);
    }

    /// Dilation, then erosion (fills holes smaller than the square).
    pub(super) fn close(&mut self, mask: &mut [u8], w: usize, h: usize, k: usize) {
        self.filter(mask, w, h, k, true);
        self.filter(mask, w, h, k, false);
    }

    /// Each pixel to 255 where any (`grow`) or every (not `grow`) pixel of the mask within
    /// L∞ distance `k` of it is foreground, else 0: `k` times the same within distance 1
    /// (the square of radius `k` is `k` such steps, inside the mask's rectangle too).
    fn filter(&mut self, mask: &mut [u8], w: usize, h: usize, k: usize, grow: bool) {
        debug_assert_eq!(mask.len(), w * h);
        if w == 0 || h == 0 {
            return;
        }
        for p in mask.iter_mut() {
            *p = if *p != 0 { 255 } else { 0 };
        }
        for _ in 0..k {
            if grow {
                self.step(mask, w, |a, b| a | b);
            } else {
                self.step(mask, w, |a, b| a & b);
            }
        }
    }

    /// One step of radius 1 on a 0 / 255 mask: along the rows into the scratch, then along
    /// the columns back (each a pass over whole slices, which vectorizes).
    fn step(&mut self, mask: &mut [u8], w: usize, op: impl Fn(u8, u8) -> u8 + Copy) {
        let with = |dst: &mut [u8], src: &[u8]| {
            for (d, &s) in dst.iter_mut().zip(src) {
                *d = op(*d, s);
            }
        };
        self.tmp.clear();
        self.tmp.extend_from_slice(mask);
        for (src, dst) in mask.chunks_exact(w).zip(self.tmp.chunks_exact_mut(w)) {
            with(&mut dst[1..], &src[..w - 1]);
            with(&mut dst[..w - 1], &src[1..]);
        }
        mask.copy_from_slice(&self.tmp);
        let n = mask.len();
        with(&mut mask[w..], &self.tmp[..n - w]);
        with(&mut mask[..n - w], &self.tmp[w..]);
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)] // a failed test panics by design
    use super::*;
    use image::GrayImage;
    use imageproc::distance_transform::Norm;

    /// Random masks of several sizes and densities, radii 1 to 3: every pixel as imageproc's.
    /// (Where a mask has no pixel of the other kind at all, imageproc's distance transform
    /// counts every pixel w + h away from one, so a mask narrower than the square, w + h ≤ k,
    /// would be emptied or filled there; a region of the detector is at least 32 px a side.)
    #[test]
    fn open_and_close_give_imageprocs_masks() {
        let mut state = 0x2545_f491_4f6c_dd1d_u64;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        };
        let mut m = Morphology::default();
        for (w, h) in [(1, 1), (1, 7), (9, 1), (5, 4), (23, 17), (64, 40)] {
            for density in [10, 50, 90] {
                for k in (1..=3u8).filter(|&k| w + h > k as usize) {
                    let bytes: Vec<u8> = (0..w * h).map(|_| if next() % 100 < density { 255 } else { 0 }).collect();
                    for open in [true, false] {
                        let mut want = GrayImage::from_raw(w as u32, h as u32, bytes.clone()).unwrap();
                        let mut got = bytes.clone();
                        if open {
                            imageproc::morphology::open_mut(&mut want, Norm::LInf, k);
                            m.open(&mut got, w, h, k as usize);
                        } else {
                            imageproc::morphology::close_mut(&mut want, Norm::LInf, k);
                            m.close(&mut got, w, h, k as usize);
                        }
                        assert_eq!(got, want.into_raw(), "{w} × {h}, {density} %, k {k}, open {open}");
                    }
                }
            }
        }
    }

    /// A mask all of one kind stays so (no pixel of the other kind is within any distance).
    #[test]
    fn a_full_or_empty_mask_stays_so() {
        let mut m = Morphology::default();
        for v in [0u8, 255] {
            for k in 1..=4 {
                let mut mask = vec![v; 6];
                m.open(&mut mask, 3, 2, k);
                m.close(&mut mask, 3, 2, k);
                assert_eq!(mask, vec![v; 6], "{v}, k {k}");
            }
        }
    }
}
