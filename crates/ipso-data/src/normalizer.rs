//! Per-dimension min-max normaliser to [-1, 1], fitted on a dataset and saved with a model.

use serde::{Deserialize, Serialize};

/// Ranges narrower than this are treated as constant: they are mapped with a unit scale
/// around their midpoint instead of being blown up.
const MIN_RANGE: f32 = 1e-6;

/// Additive guard in the denominator, as LeRobot's min-max formula has it.
const EPS: f32 = 1e-8;

/// Maps x to (x - min) / (max - min + 1e-8) · 2 - 1, per dimension.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MinMaxNormalizer {
    /// Per-dimension minimum.
    pub min: Vec<f32>,
    /// Per-dimension maximum.
    pub max: Vec<f32>,
}

impl MinMaxNormalizer {
    /// Fit on row-major (N, dim) data. Fails on empty or non-finite input.
    pub fn fit(data: &[f32], dim: usize) -> Result<Self, String> {
        if dim == 0 || data.is_empty() || !data.len().is_multiple_of(dim) {
            return Err(format!(
                "cannot fit a normaliser on {} values of width {dim}",
                data.len()
            ));
        }
        let mut min = vec![f32::INFINITY; dim];
        let mut max = vec![f32::NEG_INFINITY; dim];
        for row in data.chunks_exact(dim) {
            for (j, &v) in row.iter().enumerate() {
                if !v.is_finite() {
                    return Err(format!("non-finite value {v} in dimension {j}"));
                }
                min[j] = min[j].min(v);
                max[j] = max[j].max(v);
            }
        }
        Ok(Self { min, max })
    }

    /// Check a loaded normaliser: as many minima as maxima, all finite, and min <= max in every
    /// dimension (min == max is a constant dimension, which is only shifted, as LeRobot does; a
    /// min above its max can only come from a broken or hand-edited file).
    pub fn check(&self) -> Result<(), String> {
        if self.min.len() != self.max.len() {
            return Err(format!(
                "{} minima but {} maxima",
                self.min.len(),
                self.max.len()
            ));
        }
        for (j, (lo, hi)) in self.min.iter().zip(&self.max).enumerate() {
            if !lo.is_finite() || !hi.is_finite() {
                return Err(format!("dimension {j}: min {lo} / max {hi} is not finite"));
            }
            if lo > hi {
                return Err(format!("dimension {j}: min {lo} is above max {hi}"));
            }
        }
        Ok(())
    }

    /// Width of the vectors this normaliser handles.
    pub fn dim(&self) -> usize {
        self.min.len()
    }

    fn scale_offset(&self, j: usize) -> (f32, f32) {
        let range = self.max[j] - self.min[j];
        if range < MIN_RANGE {
            // Constant dimension: shift its value to 0, keep units.
            (1.0, -0.5 * (self.max[j] + self.min[j]))
        } else {
            let s = 2.0 / (range + EPS);
            (s, -self.min[j] * s - 1.0)
        }
    }

    /// Normalise row-major (N, dim) values in place.
    pub fn normalize(&self, data: &mut [f32]) {
        let d = self.dim();
        for (i, v) in data.iter_mut().enumerate() {
            let (s, o) = self.scale_offset(i % d);
            *v = *v * s + o;
        }
    }

    /// Undo [`Self::normalize`] in place.
    pub fn unnormalize(&self, data: &mut [f32]) {
        let d = self.dim();
        for (i, v) in data.iter_mut().enumerate() {
            let (s, o) = self.scale_offset(i % d);
            *v = (*v - o) / s;
        }
    }

    /// d(normalised)/d(raw) of dimension `j` (maps world-unit gradients into policy space).
    pub fn scale(&self, j: usize) -> f32 {
        self.scale_offset(j % self.dim()).0
    }

    /// Repeat this normaliser `times` times (for `times` stacked steps of a vector).
    pub fn tiled(&self, times: usize) -> Self {
        Self {
            min: self.min.repeat(times),
            max: self.max.repeat(times),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn maps_range_to_unit_interval_and_back() {
        let data = [0.0, 10.0, 4.0, 20.0, 2.0, 15.0];
        let n = MinMaxNormalizer::fit(&data, 2).unwrap();
        assert_eq!(n.min, vec![0.0, 10.0]);
        assert_eq!(n.max, vec![4.0, 20.0]);
        let mut x = data;
        n.normalize(&mut x);
        let want = [-1.0, -1.0, 1.0, 1.0, 0.0, 0.0];
        for (a, b) in x.iter().zip(want) {
            assert!((a - b).abs() < 1e-6, "{a} vs {b}");
        }
        n.unnormalize(&mut x);
        for (a, b) in x.iter().zip(data) {
            assert!((a - b).abs() < 1e-5);
        }
    }

    #[test]
    fn constant_dimension_is_centred_not_blown_up() {
        let n = MinMaxNormalizer::fit(&[3.0, 3.0, 3.0], 1).unwrap();
        let mut x = [3.0, 4.0];
        n.normalize(&mut x);
        assert_eq!(x, [0.0, 1.0]);
    }

    #[test]
    fn rejects_bad_input() {
        assert!(MinMaxNormalizer::fit(&[], 2).is_err());
        assert!(MinMaxNormalizer::fit(&[1.0, 2.0, 3.0], 2).is_err());
        assert!(MinMaxNormalizer::fit(&[1.0, f32::NAN], 2).is_err());
    }
}
