//! The evaluation shared between the caller's threads: the prepared target leaves in
//! [`SHARED_CHUNKS`] contiguous runs that the threads claim one at a time.

use super::evaluate::{check_knobs, evaluate_range, Knobs};
use super::targets::TargetTree;
use super::{Treecode, TreecodeError, TreecodeStats};
use crate::aero::simd::{PointSlices, VelocitySlicesMut};
use crate::parallel::{Claims, End, Par};

/// Runs one closure on every thread the caller has, telling each the [`End`] of the work it
/// claims from (the calling thread [`End::Front`]), and returns when each has finished with it;
/// a thread that has not started it by then may skip it ([`Treecode::evaluate_shared`]). The
/// one-thread form is `|job| job(End::Front)`.
pub type Share<'f> = dyn FnMut(&(dyn Fn(End) + Sync)) + 'f;

/// Target chunks of [`Treecode::evaluate_shared`]: each about 1/16 of the targets, so that a
/// thread that falls behind (a vCPU the host has paused, or one running slowly) holds up the
/// others by at most one chunk's work instead of a half.
pub const SHARED_CHUNKS: usize = 16;

impl Treecode {
    /// Velocities (m/s) induced by the built segments at `targets`, written (not added) to `out`.
    /// `theta` is the opening parameter (module docs), `core_radius_m` the offset core of the near
    /// field. Single thread; allocation-free within the capacity. Callers with threads of their
    /// own run [`Treecode::prepare_targets`], [`Treecode::evaluate_shared`] and
    /// [`Treecode::finish`] instead (bit-identical for any thread count).
    pub fn velocities(
        &mut self,
        targets: &PointSlices<'_>,
        theta: f64,
        core_radius_m: f64,
        out: &mut VelocitySlicesMut<'_>,
    ) -> Result<TreecodeStats, TreecodeError> {
        self.velocities_par(targets, theta, core_radius_m, out, Par::seq())
    }

    /// [`Treecode::velocities`] on the threads of `par`, which claim the chunks of
    /// [`Treecode::evaluate_shared`]; bit-identical to the one-thread result.
    pub fn velocities_par(
        &mut self,
        targets: &PointSlices<'_>,
        theta: f64,
        core_radius_m: f64,
        out: &mut VelocitySlicesMut<'_>,
        mut par: Par<'_>,
    ) -> Result<TreecodeStats, TreecodeError> {
        self.prepare_targets(targets, out.len())?;
        let stats = self.evaluate_shared(theta, core_radius_m, &mut |job| par.share(job))?;
        self.finish(out);
        Ok(stats)
    }

    /// Evaluates the prepared targets ([`Treecode::prepare_targets_forked`]) in
    /// [`SHARED_CHUNKS`] contiguous runs of target leaves that the threads behind `share` claim
    /// one at a time ([`crate::parallel::claims`]), then leaves the result for [`Treecode::finish`].
    /// A thread takes the next chunk when it is done with its last, so the work follows the
    /// speed each thread actually gets: on a virtual machine one vCPU is often slowed or paused
    /// for milliseconds while the other runs on, and a fixed split into halves waits for the
    /// slow one. Each target's sum is its leaf's walk whichever thread runs it, so the result
    /// is bit-identical to [`Treecode::velocities`] for any thread count and any claim order;
    /// the work counts are summed per chunk and so are the same too.
    pub fn evaluate_shared(
        &mut self,
        theta: f64,
        core_radius_m: f64,
        share: &mut Share<'_>,
    ) -> Result<TreecodeStats, TreecodeError> {
        use core::sync::atomic::{AtomicU64, Ordering};
        check_knobs(theta, core_radius_m)?;
        if !self.src.built {
            return Err(TreecodeError::NotBuilt);
        }
        let knobs = Knobs::new(theta, self.f32_theta, self.f32_far, self.error_control());
        let arch = self.arch;
        let (src, tgt) = (&self.src, &self.tgt);
        let n = tgt.pts[0].len();
        let [ou, ov, ow] = &mut self.out_sorted;
        let (mut ru, mut rv, mut rw) = (&mut ou[..n], &mut ov[..n], &mut ow[..n]);
        let chunks = Claims::new(core::array::from_fn::<_, SHARED_CHUNKS, _>(|c| {
            // `part_leaves` gives consecutive leaf runs, so the chunks take the outputs in turn.
            let leaves = part_leaves(tgt, c, SHARED_CHUNKS);
            let n_t = targets_in(tgt, &leaves);
            let (u, r) = core::mem::take(&mut ru).split_at_mut(n_t);
            ru = r;
            let (v, r) = core::mem::take(&mut rv).split_at_mut(n_t);
            rv = r;
            let (w, r) = core::mem::take(&mut rw).split_at_mut(n_t);
            rw = r;
            (n_t > 0).then_some((leaves, u, v, w))
        }));
        debug_assert!(ru.is_empty() && rv.is_empty() && rw.is_empty());
        let counts = [const { AtomicU64::new(0) }; 3];
        let job = |end: End| {
            while let Some((leaves, u, v, w)) = chunks.claim(end) {
                let st = evaluate_range(arch, src, tgt, leaves, knobs, core_radius_m, u, v, w);
                counts[0].fetch_add(st.near_pairs, Ordering::Relaxed);
                counts[1].fetch_add(st.near_pairs_f32, Ordering::Relaxed);
                counts[2].fetch_add(st.far_evaluations, Ordering::Relaxed);
            }
        };
        share(&job);
        // Every chunk is claimed by now if `share` ran `job` here; if it did not, this run
        // does the rest (nothing when nothing is left).
        job(End::Front);
        Ok(TreecodeStats {
            near_pairs: counts[0].load(Ordering::Relaxed),
            near_pairs_f32: counts[1].load(Ordering::Relaxed),
            far_evaluations: counts[2].load(Ordering::Relaxed),
        })
    }
}

/// Target leaves of part `part` of `n_parts`: contiguous runs holding about equal numbers of
/// targets (split by cumulative count, so it depends only on the target tree).
fn part_leaves(t: &TargetTree, part: usize, n_parts: usize) -> core::ops::Range<usize> {
    let n = t.pts[0].len();
    let bound = |p: usize| -> usize {
        if p == 0 {
            return 0;
        }
        if p >= n_parts {
            return t.leaves.len();
        }
        let target = n * p / n_parts;
        // First leaf whose start is at or past `target`.
        t.leaves
            .partition_point(|&li| (t.nodes[li as usize].start as usize) < target)
    };
    bound(part)..bound(part + 1)
}

/// Number of targets in the target leaves `leaves`.
fn targets_in(t: &TargetTree, leaves: &core::ops::Range<usize>) -> usize {
    if leaves.is_empty() {
        return 0;
    }
    let first = t.nodes[t.leaves[leaves.start] as usize].start as usize;
    let last = t.nodes[t.leaves[leaves.end - 1] as usize].end as usize;
    last - first
}
