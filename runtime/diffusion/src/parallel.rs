//! Data parallelism for the CPU backend: a batch is cut in two halves that run at the
//! same time ([`drom_core::parallel`]).
//!
//! The U-Net's tensors are small (`[10, 32..256, 8..64]` when sampling), so the CPU
//! backend's operation-level parallelism mostly waits: at batch 10 a second thread made
//! a forward pass only 10% faster (49 vs 54 ms). Two halves that never synchronise keep
//! both cores busy.

use burn::prelude::*;

/// Whether `device` computes on this machine's CPU cores (`flex`, with or without autodiff).
pub(crate) fn on_cpu(device: &Device) -> bool {
    device.clone().without_autodiff() == Device::flex()
}

/// Where a batch of `batch` items is cut (the first half's length), if it is cut.
pub(crate) fn split_point(batch: usize, device: &Device) -> Option<usize> {
    (batch >= 2 && on_cpu(device) && drom_core::parallel::halves_run_together())
        .then(|| batch.div_ceil(2))
}

pub(crate) use drom_core::parallel::join_halves as join;

/// The two halves of a batch-first tensor cut at `at`.
pub(crate) fn halves<const D: usize>(t: Tensor<D>, at: usize) -> (Tensor<D>, Tensor<D>) {
    let batch = t.dims()[0];
    (t.clone().narrow(0, 0, at), t.narrow(0, at, batch - at))
}

/// [`halves`] for a boolean tensor.
pub(crate) fn bool_halves<const D: usize>(
    t: Tensor<D, Bool>,
    at: usize,
) -> (Tensor<D, Bool>, Tensor<D, Bool>) {
    let batch = t.dims()[0];
    (t.clone().narrow(0, 0, at), t.narrow(0, at, batch - at))
}
