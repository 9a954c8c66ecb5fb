//! Feature maps as zero-padded, channels-last buffers.
//!
//! A batch of `n` maps of `h` x `w` pixels and `c` channels is stored as (n, h + 2p, w + 2p, c):
//! every map carries a border of `p` zero pixels. A k x k convolution with padding `≤ p` then
//! reads, for one output pixel and one kernel row, `k · c` contiguous values — one row of A for
//! the packed GEMM, with no im2col copy. Passes that write a map touch its interior only, so the
//! border stays zero once the buffer is allocated zeroed.

/// Sizes of a padded (n, h, w, c) buffer with a border of `p` pixels.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct Dims {
    /// Maps in the batch.
    pub(crate) n: usize,
    /// Interior height, pixels.
    pub(crate) h: usize,
    /// Interior width, pixels.
    pub(crate) w: usize,
    /// Channels.
    pub(crate) c: usize,
    /// Border width, pixels.
    pub(crate) p: usize,
}

impl Dims {
    /// Dims of `n` maps of h x w x c with border `p`.
    pub(crate) fn new(n: usize, h: usize, w: usize, c: usize, p: usize) -> Self {
        Self { n, h, w, c, p }
    }

    /// Padded width, pixels.
    pub(crate) fn wp(&self) -> usize {
        self.w + 2 * self.p
    }

    /// Floats per map (padded).
    pub(crate) fn sample_len(&self) -> usize {
        (self.h + 2 * self.p) * self.wp() * self.c
    }

    /// Floats of the whole batch.
    pub(crate) fn len(&self) -> usize {
        self.n * self.sample_len()
    }

    /// A zeroed buffer of this shape.
    pub(crate) fn zeros(&self) -> Vec<f32> {
        vec![0.0; self.len()]
    }

    /// Offset of interior pixel (`y`, `x`) of map `b`, channel 0.
    pub(crate) fn at(&self, b: usize, y: usize, x: usize) -> usize {
        b * self.sample_len() + ((y + self.p) * self.wp() + x + self.p) * self.c
    }

    /// Offset of padded pixel (`y`, `x`) (border included) of map `b`, channel 0.
    pub(crate) fn padded_at(&self, b: usize, y: usize, x: usize) -> usize {
        b * self.sample_len() + (y * self.wp() + x) * self.c
    }

    /// Offsets of the `w · c`-long interior rows of map `b`.
    pub(crate) fn rows(&self, b: usize) -> impl Iterator<Item = usize> + '_ {
        (0..self.h).map(move |y| self.at(b, y, 0))
    }
}

#[cfg(test)]
mod tests {
    use super::Dims;

    #[test]
    fn offsets_skip_the_border() {
        let d = Dims::new(2, 3, 4, 5, 1);
        assert_eq!(d.sample_len(), 5 * 6 * 5);
        assert_eq!(d.at(0, 0, 0), (6 + 1) * 5);
        assert_eq!(d.at(1, 2, 3), d.sample_len() + (3 * 6 + 4) * 5);
        assert_eq!(d.padded_at(1, 0, 0), d.sample_len());
        assert_eq!(d.rows(0).count(), 3);
    }
}
