//! The collective operations data-parallel training needs, over one process ([`Solo`]) or
//! MPI (`MpiWorld`, feature `mpi`). Every method is collective: all processes call
//! it in the same order with buffers of the same length, or the job waits.

/// Collective operations over the processes of one training job.
pub trait Collective {
    /// This process's rank, `0..size`.
    fn rank(&self) -> usize;
    /// Processes in the job.
    fn size(&self) -> usize;
    /// Element-wise sum over all processes, in place. Integer, so exact in any order.
    fn sum_i64(&self, buf: &mut [i64]);
    /// Element-wise maximum over all processes, in place.
    fn max_f64(&self, buf: &mut [f64]);
    /// Element-wise sum over all processes, in place. Exact only where at most one process
    /// holds a non-zero value per entry, which is how training uses it (per-sample stats).
    fn sum_f64(&self, buf: &mut [f64]);
    /// Every process's `local` (all of the same length), concatenated in rank order.
    fn gather_u64(&self, local: &[u64]) -> Vec<u64>;
    /// Every process's `local` (of any length), concatenated in rank order.
    fn gather_f64(&self, local: &[f64]) -> Vec<f64>;
    /// Ends every process of the job with `code`: a process that fails alone must not leave
    /// the others waiting in a collective.
    fn abort(&self, code: i32) -> !;
}

/// The job of one process: every collective is the identity.
#[derive(Debug, Clone, Copy, Default)]
pub struct Solo;

impl Collective for Solo {
    fn rank(&self) -> usize {
        0
    }
    fn size(&self) -> usize {
        1
    }
    fn sum_i64(&self, _: &mut [i64]) {}
    fn max_f64(&self, _: &mut [f64]) {}
    fn sum_f64(&self, _: &mut [f64]) {}
    fn gather_u64(&self, local: &[u64]) -> Vec<u64> {
        local.to_vec()
    }
    fn gather_f64(&self, local: &[f64]) -> Vec<f64> {
        local.to_vec()
    }
    fn abort(&self, code: i32) -> ! {
        std::process::exit(code)
    }
}

/// The process count an MPI launcher (`mpirun`, `srun`) gave this process, read from the
/// variables OpenMPI and PMI (MPICH, `srun --mpi=pmi2`) set; `None` when not started by one.
pub fn launched_size() -> Option<usize> {
    ["OMPI_COMM_WORLD_SIZE", "PMI_SIZE"]
        .iter()
        .find_map(|v| std::env::var(v).ok()?.parse().ok())
}

/// The contiguous share `lo..hi` of `n` items that rank `rank` of `size` takes (the first
/// `n % size` ranks take one more).
pub fn share(n: usize, rank: usize, size: usize) -> std::ops::Range<usize> {
    let (q, r) = (n / size, n % size);
    let lo = rank * q + rank.min(r);
    lo..lo + q + usize::from(rank < r)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shares_tile_the_range() {
        for n in 0..20 {
            for size in 1..6 {
                let mut next = 0;
                for rank in 0..size {
                    let s = share(n, rank, size);
                    assert_eq!(s.start, next);
                    assert!(s.len() == n / size || s.len() == n / size + 1);
                    next = s.end;
                }
                assert_eq!(next, n);
            }
        }
    }
}
