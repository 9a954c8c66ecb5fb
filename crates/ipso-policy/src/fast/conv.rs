//! 1-D convolutions over padded, channels-last activations, as one GEMM each.
//!
//! Activations of shape (B, T, C) are stored as (B, T + 2P, C): every sample carries `P` zero
//! rows before and after its `T` positions ([`PAD`] = P). A convolution with `taps` taps, stride
//! `s` and padding `p ≤ P` then reads, for output position `t`, the `taps · C` contiguous values
//! starting at padded row `s·t + P - p` — one row of A for [`PackedLinear::run`].
//!
//! ConvTranspose1d(C, C, 4, stride 2, padding 1) is rewritten as a 3-tap stride-1 convolution
//! with 2C outputs per input position: columns [0, C) give output position 2t and [C, 2C) give
//! 2t + 1, which are the two consecutive rows of the (2T, C) output.
//!
//! Taps that fall on pad rows multiply zeros (30% of the work at T = 4 with 5 taps), so for
//! batches of at least [`GROUP_MIN`] samples the rows are ordered position-major and split into
//! groups of positions with the same taps inside the input ([`Group`]); each group is one GEMM
//! over just those taps' rows of W (the skipped terms are exact zeros: results are unchanged).

use super::gemm::PackedLinear;

/// Zero rows stored before and after each sample's positions.
pub(crate) const PAD: usize = 2;

/// Length of a padded (B, T, C) buffer.
pub(crate) fn padded_len(nb: usize, t: usize, c: usize) -> usize {
    nb * (t + 2 * PAD) * c
}

/// Offset of sample `b`'s first (unpadded) position in a padded (·, T, C) buffer.
pub(crate) fn interior(b: usize, t: usize, c: usize) -> usize {
    (b * (t + 2 * PAD) + PAD) * c
}

/// Set the pad rows of every sample of a padded (B, T, C) buffer to zero.
pub(crate) fn zero_pads(buf: &mut [f32], nb: usize, t: usize, c: usize) {
    let stride = (t + 2 * PAD) * c;
    for sample in buf.chunks_exact_mut(stride).take(nb) {
        sample[..PAD * c].fill(0.0);
        sample[(PAD + t) * c..].fill(0.0);
    }
}

/// Fewest samples for which the rows are split into [`Group`]s (smaller batches: one GEMM).
pub(crate) const GROUP_MIN: usize = 12;

/// GEMM rows `rows` (indices into the offset tables) whose taps `taps` lie inside the input.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Group {
    /// Row indices.
    pub(crate) rows: std::ops::Range<usize>,
    /// Taps read (the others fall on zero pad rows).
    pub(crate) taps: std::ops::Range<usize>,
}

/// Row-offset tables reused across calls.
#[derive(Default)]
pub(crate) struct Rows {
    a: Vec<usize>,
    c: Vec<usize>,
    groups: Vec<Group>,
    /// Whether GEMMs may split their columns over two threads (set for single-chunk batches).
    pub(crate) split: bool,
}

/// A convolution layer (or a ConvTranspose rewritten as one) with its packed weights.
pub(crate) struct Conv {
    /// Weights (taps · C_in, N) in tap-major order, and bias.
    pub(crate) lin: PackedLinear,
    /// Input channels.
    pub(crate) c_in: usize,
    /// Taps read per output row.
    pub(crate) taps: usize,
    /// Input positions advanced per output row.
    pub(crate) stride: usize,
    /// Zero positions assumed before the first input position.
    pub(crate) pad: usize,
    /// Output positions written per row (1, or 2 for the transposed convolution).
    pub(crate) out_per_row: usize,
}

impl Conv {
    /// Output channels per position.
    pub(crate) fn c_out(&self) -> usize {
        self.lin.n() / self.out_per_row
    }

    /// Output length for an input of length `t_in`.
    pub(crate) fn t_out(&self, t_in: usize) -> usize {
        if self.out_per_row == 2 {
            2 * t_in
        } else {
            (t_in + 2 * self.pad - self.taps) / self.stride + 1
        }
    }

    /// `y = conv(x)` for `nb` samples of length `t_in`; `y` is resized and its pads zeroed.
    pub(crate) fn run(&self, x: &[f32], nb: usize, t_in: usize, y: &mut Vec<f32>, rows: &mut Rows) {
        let split = rows.split;
        let t_out = self.t_out(t_in);
        let c_out = self.c_out();
        y.resize(padded_len(nb, t_out, c_out), 0.0);
        self.plan(nb, t_in, &mut rows.a, &mut rows.c, &mut rows.groups);
        for g in &rows.groups {
            let (a, c) = (&rows.a[g.rows.clone()], &rows.c[g.rows.clone()]);
            let ks = g.taps.start * self.c_in..g.taps.end * self.c_in;
            self.lin.run_part(x, a, y, c, split, ks, None);
        }
        zero_pads(y, nb, t_out, c_out);
    }

    /// Taps of output row `s` (of a sample) that read input positions inside `[0, t_in)`.
    fn live_taps(&self, s: usize, t_in: usize) -> std::ops::Range<usize> {
        let first = (self.stride * s) as isize - self.pad as isize;
        let lo = (-first).clamp(0, self.taps as isize) as usize;
        let hi = (t_in as isize - first).clamp(lo as isize, self.taps as isize) as usize;
        if lo < hi { lo..hi } else { 0..self.taps }
    }

    /// Offsets as [`Conv::offsets`] and the [`Group`]s of rows to run: for `nb >=`
    /// [`GROUP_MIN`], rows position-major (all samples' row 0, then row 1, ...) with one group
    /// per run of positions sharing their live taps; else sample-major, one group of all taps.
    pub(crate) fn plan(
        &self,
        nb: usize,
        t_in: usize,
        a: &mut Vec<usize>,
        c: &mut Vec<usize>,
        groups: &mut Vec<Group>,
    ) {
        groups.clear();
        if nb < GROUP_MIN || self.taps == 1 {
            self.offsets(nb, t_in, a, c);
            groups.push(Group {
                rows: 0..a.len(),
                taps: 0..self.taps,
            });
            return;
        }
        let (t_out, c_out) = (self.t_out(t_in), self.c_out());
        let rows_per_sample = t_out / self.out_per_row;
        a.clear();
        c.clear();
        for s in 0..rows_per_sample {
            let taps = self.live_taps(s, t_in);
            match groups.last_mut() {
                Some(g) if g.taps == taps => g.rows.end += nb,
                _ => groups.push(Group {
                    rows: a.len()..a.len() + nb,
                    taps,
                }),
            }
            for b in 0..nb {
                let a_row = b * (t_in + 2 * PAD) + self.stride * s + PAD - self.pad;
                a.push(a_row * self.c_in);
                c.push(interior(b, t_out, c_out) + s * self.lin.n());
            }
        }
    }

    /// GEMM row offsets of `conv(x)` for `nb` samples of length `t_in`: where each row of A
    /// starts in the padded input (`a`) and where each output row starts (`c`).
    pub(crate) fn offsets(&self, nb: usize, t_in: usize, a: &mut Vec<usize>, c: &mut Vec<usize>) {
        let t_out = self.t_out(t_in);
        let c_out = self.c_out();
        let rows_per_sample = t_out / self.out_per_row;
        a.clear();
        c.clear();
        for b in 0..nb {
            for s in 0..rows_per_sample {
                let a_row = b * (t_in + 2 * PAD) + self.stride * s + PAD - self.pad;
                a.push(a_row * self.c_in);
                c.push(interior(b, t_out, c_out) + s * self.lin.n());
            }
        }
    }
}

/// ConvTranspose1d(C, C, 4, 2, 1) as a 3-tap convolution: the torch kernel tap used by GEMM tap
/// `j` for the even output position 2t (`EVEN[j]`) and the odd one 2t + 1 (`ODD[j]`).
pub(crate) const EVEN: [Option<usize>; 3] = [Some(3), Some(1), None];
/// See [`EVEN`].
pub(crate) const ODD: [Option<usize>; 3] = [None, Some(2), Some(0)];
