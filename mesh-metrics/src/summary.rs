//! Summaries of a per-triangle metric over a mesh or a data set.

/// Order statistics of a sample.
#[derive(Debug, Clone, PartialEq)]
/// Serialises (with the `serde` feature) without the sorted sample.
///
/// ```
/// use mesh_metrics::Summary;
/// let s = Summary::of(&[4.0, 1.0, 3.0, 2.0]).unwrap();
/// assert_eq!((s.count, s.min, s.max, s.mean, s.median), (4, 1.0, 4.0, 2.5, 2.5));
/// ```
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
pub struct Summary {
    /// Number of values.
    pub count: usize,
    /// Mean.
    pub mean: f64,
    /// Median (quantile 0.5).
    pub median: f64,
    /// Minimum.
    pub min: f64,
    /// Maximum.
    pub max: f64,
    /// Quantiles 0.1 and 0.9.
    pub q10: f64,
    /// See `q10`.
    pub q90: f64,
    #[cfg_attr(feature = "serde", serde(skip))]
    sorted: Vec<f64>,
}

impl Summary {
    /// Summary of the values; `None` when there are none. NaN values are ignored.
    ///
    /// ```
    /// use mesh_metrics::Summary;
    /// assert!(Summary::of(&[]).is_none());
    /// assert_eq!(Summary::of(&[f64::NAN, 2.0]).unwrap().count, 1);
    /// ```
    pub fn of(values: &[f64]) -> Option<Summary> {
        let mut sorted: Vec<f64> = values.iter().copied().filter(|v| !v.is_nan()).collect();
        if sorted.is_empty() {
            return None;
        }
        sorted.sort_by(f64::total_cmp);
        let count = sorted.len();
        let mean = sorted.iter().sum::<f64>() / count as f64;
        let mut s = Summary {
            count,
            mean,
            median: 0.0,
            min: sorted[0],
            max: sorted[count - 1],
            q10: 0.0,
            q90: 0.0,
            sorted,
        };
        s.median = s.quantile(0.5);
        s.q10 = s.quantile(0.1);
        s.q90 = s.quantile(0.9);
        Some(s)
    }

    /// Quantile `q ∈ [0, 1]` with linear interpolation between order statistics.
    ///
    /// ```
    /// use mesh_metrics::Summary;
    /// let s = Summary::of(&[1.0, 2.0, 3.0, 4.0, 5.0]).unwrap();
    /// assert_eq!((s.quantile(0.0), s.quantile(0.25), s.quantile(1.0)), (1.0, 2.0, 5.0));
    /// ```
    pub fn quantile(&self, q: f64) -> f64 {
        let q = if q.is_nan() { 0.5 } else { q.clamp(0.0, 1.0) };
        let x = q * (self.count - 1) as f64;
        let (i, f) = (x.floor() as usize, x - x.floor());
        if i + 1 < self.count {
            let (a, b) = (self.sorted[i], self.sorted[i + 1]);
            if f == 0.0 { a } else { a + (b - a) * f }
        } else {
            self.sorted[i]
        }
    }

    /// Fraction of values strictly below `t`.
    ///
    /// ```
    /// use mesh_metrics::Summary;
    /// let s = Summary::of(&[1.0, 2.0, 3.0, 4.0]).unwrap();
    /// assert_eq!(s.fraction_below(3.0), 0.5);
    /// ```
    pub fn fraction_below(&self, t: f64) -> f64 {
        self.sorted.partition_point(|&v| v < t) as f64 / self.count as f64
    }

    /// Counts in `bins` equal bins over `[lo, hi]`; values outside are clamped into the end
    /// bins (the last bin is closed).
    ///
    /// ```
    /// use mesh_metrics::Summary;
    /// let s = Summary::of(&[0.1, 0.2, 0.7, 1.0, 5.0]).unwrap();
    /// // Two bins over [0, 1]; 5.0 is clamped into the last.
    /// assert_eq!(s.histogram(2, 0.0, 1.0), vec![2, 3]);
    /// ```
    pub fn histogram(&self, bins: usize, lo: f64, hi: f64) -> Vec<usize> {
        let mut h = vec![0usize; bins.max(1)];
        let w = (hi - lo) / h.len() as f64;
        for &v in &self.sorted {
            let i = if w > 0.0 { ((v - lo) / w).floor() } else { 0.0 };
            let i = if i.is_nan() {
                0
            } else {
                (i.max(0.0) as usize).min(h.len() - 1)
            };
            h[i] += 1;
        }
        h
    }
}
