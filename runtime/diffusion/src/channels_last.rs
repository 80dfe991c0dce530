//! The U-Net's convolutions and group norm on channels-last activations `[B, T, C]`, each
//! convolution one matrix product for the whole batch.
//!
//! burn's CPU convolution runs one product per batch item whose width is the sequence
//! length: 8 at the U-Net's deepest level, where the 256 × 1280 weights hold most of the
//! parameters and are streamed again for every item, forward and in both backward
//! products. Laid side by side, the kernel's shifted copies of the input make
//! `[B·T, k·C]` rows against one `[k·C, C_out]` weight, and autodiff's backward is two
//! products of the same shapes. The weights are kept in that layout, since a copy of every
//! weight per pass cost as much as the convolutions saved; they are initialised as burn
//! initialises its convolutions, and tests check each forward against burn's.

use burn::module::Param;
use burn::nn::conv::{Conv1d, Conv1dConfig, ConvTranspose1d, ConvTranspose1dConfig};
use burn::nn::{GroupNorm, PaddingConfig1d};
use burn::prelude::*;

/// `x` shifted `by` steps along time (`[B, T, C]`), zeros entering: `shifted(x, 1)[t] =
/// x[t − 1]`, `shifted(x, −1)[t] = x[t + 1]`.
fn shifted(x: Tensor<3>, by: isize) -> Tensor<3> {
    let [b, t, c] = x.dims();
    let n = by.unsigned_abs().min(t);
    if n == 0 {
        return x;
    }
    let zeros = Tensor::<3>::zeros([b, n, c], &x.device());
    if by > 0 {
        Tensor::cat(vec![zeros, x.narrow(1, 0, t - n)], 1)
    } else {
        Tensor::cat(vec![x.narrow(1, n, t - n), zeros], 1)
    }
}

/// A 1-D convolution on `[B, T, C_in]` whose weight is kept as the product's right side,
/// so neither pass copies it: `[k·C_in, C_out]`, row `j·C_in + c` weighing input channel
/// `c` at tap `j` (burn's `Conv1d` holds `[C_out, C_in, k]`).
#[derive(Module, Debug)]
pub(crate) struct TapConv {
    pub(crate) weight: Param<Tensor<2>>,
    pub(crate) bias: Option<Param<Tensor<1>>>,
    kernel: usize,
    stride: usize,
}

impl TapConv {
    /// Stride 1 with `k / 2` zeros padded each side: the length is kept (odd `k`).
    pub(crate) fn same(c_in: usize, c_out: usize, kernel: usize, device: &Device) -> TapConv {
        let pad = kernel / 2;
        let conv = Conv1dConfig::new(c_in, c_out, kernel)
            .with_padding(PaddingConfig1d::Explicit(pad, pad))
            .init(device);
        TapConv::from_burn(&conv, 1)
    }

    /// Kernel 3, stride 2, one zero each side: halves an even length.
    pub(crate) fn down(channels: usize, device: &Device) -> TapConv {
        let conv = Conv1dConfig::new(channels, channels, 3)
            .with_stride(2)
            .with_padding(PaddingConfig1d::Explicit(1, 1))
            .init(device);
        TapConv::from_burn(&conv, 2)
    }

    /// burn's convolution, initialised as burn initialises it, in this layout.
    fn from_burn(conv: &Conv1d, stride: usize) -> TapConv {
        TapConv {
            weight: Param::from_tensor(conv_matrix(conv.weight.val()).detach()),
            bias: conv
                .bias
                .as_ref()
                .map(|b| Param::from_tensor(b.val().detach())),
            kernel: conv.kernel_size,
            stride,
        }
    }

    /// `x: [B, T, C_in]` → `[B, T, C_out]`, or `[B, T/2, C_out]` for [`down`](Self::down).
    pub(crate) fn forward(&self, x: Tensor<3>) -> Tensor<3> {
        let [b, t, c_in] = x.dims();
        let k = self.kernel;
        let rows = if self.stride == 2 {
            // out[m] = W₀·x[2m − 1] + W₁·x[2m] + W₂·x[2m + 1]; row m of `pairs` is x[2m]
            // then x[2m + 1].
            let pairs = x.reshape([b, t / 2, 2 * c_in]);
            let previous_odd = shifted(pairs.clone().narrow(2, c_in, c_in), 1);
            Tensor::cat(vec![previous_odd, pairs], 2)
        } else if k == 1 {
            x
        } else {
            // Tap j reads x[t + j − k/2].
            let pad = (k / 2) as isize;
            let taps = (0..k as isize).map(|j| shifted(x.clone(), pad - j));
            Tensor::cat(taps.collect(), 2)
        };
        product(rows, self.weight.val(), self.bias.as_ref().map(|b| b.val()))
    }
}

/// burn's conv weight `[C_out, C_in, k]` as [`TapConv`]'s `[k·C_in, C_out]`.
pub(crate) fn conv_matrix(weight: Tensor<3>) -> Tensor<2> {
    let [c_out, c_in, k] = weight.dims();
    weight.permute([2, 1, 0]).reshape([k * c_in, c_out])
}

/// The upsampling transposed convolution (kernel 4, stride 2, padding 1) of `x: [B, T,
/// C_in]`: `[B, 2T, C_out]` with `out[2m] = W₁·x[m] + W₃·x[m − 1]` and `out[2m + 1] =
/// W₂·x[m] + W₀·x[m + 1]`. The weight is kept tap-major, `[4, C_in, C_out]` (burn's
/// `ConvTranspose1d` holds `[C_in, C_out, 4]`).
#[derive(Module, Debug)]
pub(crate) struct TapConvTranspose {
    pub(crate) weight: Param<Tensor<3>>,
    pub(crate) bias: Option<Param<Tensor<1>>>,
}

impl TapConvTranspose {
    pub(crate) fn up(channels: usize, device: &Device) -> TapConvTranspose {
        let conv = ConvTranspose1dConfig::new([channels, channels], 4)
            .with_stride(2)
            .with_padding(1)
            .init(device);
        TapConvTranspose::from_burn(&conv)
    }

    fn from_burn(conv: &ConvTranspose1d) -> TapConvTranspose {
        TapConvTranspose {
            weight: Param::from_tensor(transpose_taps(conv.weight.val()).detach()),
            bias: conv
                .bias
                .as_ref()
                .map(|b| Param::from_tensor(b.val().detach())),
        }
    }

    pub(crate) fn forward(&self, x: Tensor<3>) -> Tensor<3> {
        let weight = self.weight.val();
        let [_, c_in, c_out] = weight.dims();
        let tap = |j: usize| weight.clone().narrow(0, j, 1).reshape([c_in, c_out]);
        let zeros = || Tensor::<2>::zeros([c_in, c_out], &weight.device());
        // Rows: x[m − 1], x[m], x[m + 1]; columns: the even output, then the odd one, which
        // side by side are the interleaved `[B, 2T, C_out]`.
        let matrix = Tensor::cat(
            vec![
                Tensor::cat(vec![tap(3), zeros()], 1),
                Tensor::cat(vec![tap(1), tap(2)], 1),
                Tensor::cat(vec![zeros(), tap(0)], 1),
            ],
            0,
        );
        let [b, t, _] = x.dims();
        let rows = Tensor::cat(vec![shifted(x.clone(), 1), x.clone(), shifted(x, -1)], 2);
        let bias = self.bias.as_ref().map(|bias| bias.val().repeat_dim(0, 2));
        product(rows, matrix, bias).reshape([b, 2 * t, c_out])
    }
}

/// burn's transposed-conv weight `[C_in, C_out, k]` as [`TapConvTranspose`]'s `[k, C_in,
/// C_out]`.
pub(crate) fn transpose_taps(weight: Tensor<3>) -> Tensor<3> {
    let [c_in, c_out, k] = weight.dims();
    // Through 2-D so the copy is made here: a permute alone is a strided view.
    weight
        .permute([2, 0, 1])
        .reshape([k * c_in, c_out])
        .reshape([k, c_in, c_out])
}

/// `rows: [B, T', K]` times `matrix: [K, C_out]`, plus the bias: `[B, T', C_out]`.
fn product(rows: Tensor<3>, matrix: Tensor<2>, bias: Option<Tensor<1>>) -> Tensor<3> {
    let [b, t, k] = rows.dims();
    let [_, c_out] = matrix.dims();
    let out = rows.reshape([b * t, k]).matmul(matrix);
    let out = match bias {
        Some(bias) => out + bias.unsqueeze_dim::<2>(0),
        None => out,
    };
    out.reshape([b, t, c_out])
}

/// Group norm of `x: [B, T, C]` over time and each group's channels, as burn's
/// `GroupNorm` computes it on `[B, C, T]`.
pub(crate) fn group_norm(norm: &GroupNorm, x: Tensor<3>) -> Tensor<3> {
    let [b, t, c] = x.dims();
    let groups = norm.num_groups;
    let grouped = x.reshape([b, t, groups, c / groups]);
    // Every group's channels count alike, so the mean of per-step means is the mean.
    let mean = grouped.clone().mean_dim(3).mean_dim(1);
    let centred = grouped - mean;
    let variance = centred.clone().square().mean_dim(3).mean_dim(1);
    let normalised = (centred / variance.add_scalar(norm.epsilon).sqrt()).reshape([b, t, c]);
    match (&norm.gamma, &norm.beta) {
        (Some(gamma), Some(beta)) => {
            normalised * gamma.val().reshape([1, 1, c]) + beta.val().reshape([1, 1, c])
        }
        _ => normalised,
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;
    use burn::nn::GroupNormConfig;
    use burn::tensor::Gradients;

    fn random(shape: [usize; 3], device: &Device) -> Tensor<3> {
        Tensor::<3>::random(shape, burn::tensor::Distribution::Normal(0.0, 1.0), device)
    }

    /// The largest difference between channels-last `ours` and burn's `[B, C, T]` result.
    fn gap(ours: Tensor<3>, burns: Tensor<3>) -> f32 {
        assert_eq!(ours.dims(), burns.clone().swap_dims(1, 2).dims());
        (ours - burns.swap_dims(1, 2)).abs().max().into_scalar()
    }

    #[test]
    fn same_length_convolutions_match_burns() {
        let device = Device::flex();
        device.seed(5);
        for (c_in, c_out, k) in [(8, 16, 5), (6, 4, 3), (16, 8, 1)] {
            let pad = k / 2;
            let conv = Conv1dConfig::new(c_in, c_out, k)
                .with_padding(PaddingConfig1d::Explicit(pad, pad))
                .init(&device);
            let x = random([3, 16, c_in], &device);
            let burns = conv.forward(x.clone().swap_dims(1, 2));
            let g = gap(TapConv::from_burn(&conv, 1).forward(x), burns);
            assert!(g < 1e-4, "kernel {k}: {g}");
        }
    }

    #[test]
    fn the_strided_convolution_matches_burns() {
        let device = Device::flex();
        device.seed(6);
        let conv = Conv1dConfig::new(12, 12, 3)
            .with_stride(2)
            .with_padding(PaddingConfig1d::Explicit(1, 1))
            .init(&device);
        let x = random([2, 16, 12], &device);
        let burns = conv.forward(x.clone().swap_dims(1, 2));
        let g = gap(TapConv::from_burn(&conv, 2).forward(x), burns);
        assert!(g < 1e-4, "{g}");
    }

    #[test]
    fn the_transposed_convolution_matches_burns() {
        let device = Device::flex();
        device.seed(7);
        let conv = ConvTranspose1dConfig::new([10, 6], 4)
            .with_stride(2)
            .with_padding(1)
            .init(&device);
        let x = random([2, 8, 10], &device);
        let burns = conv.forward(x.clone().swap_dims(1, 2));
        let g = gap(TapConvTranspose::from_burn(&conv).forward(x), burns);
        assert!(g < 1e-4, "{g}");
    }

    /// The largest difference between two tensors of one shape.
    fn difference<const D: usize>(a: Tensor<D>, b: Tensor<D>) -> f32 {
        assert_eq!(a.dims(), b.dims());
        (a - b).abs().max().into_scalar()
    }

    /// Backward passes of `probe · ours(x)` and of the same through burn's `burns` (on
    /// `[B, C, T]`) from one input, and the largest gap between their input gradients.
    fn backward_both(
        x_shape: [usize; 3],
        probe: Tensor<3>,
        ours: impl Fn(Tensor<3>) -> Tensor<3>,
        burns: impl Fn(Tensor<3>) -> Tensor<3>,
    ) -> (f32, Gradients, Gradients) {
        let device = probe.device();
        let data = random(x_shape, &device).into_data();
        let leaf = || Tensor::<3>::from_data(data.clone(), &device).require_grad();
        let (x_ours, x_burns) = (leaf(), leaf());
        let grads_ours = (ours(x_ours.clone()) * probe.clone()).sum().backward();
        let out_burns = burns(x_burns.clone().swap_dims(1, 2)).swap_dims(1, 2);
        let grads_burns = (out_burns * probe).sum().backward();
        let input = difference(
            x_ours.grad(&grads_ours).unwrap(),
            x_burns.grad(&grads_burns).unwrap(),
        );
        (input, grads_ours, grads_burns)
    }

    #[test]
    fn gradients_match_burns() {
        let device = Device::flex().autodiff();
        device.seed(9);
        let (b, t, c_in, c_out) = (2, 8, 6, 10);
        let convs = [
            (
                Conv1dConfig::new(c_in, c_out, 5)
                    .with_padding(PaddingConfig1d::Explicit(2, 2))
                    .init(&device),
                1,
            ),
            (
                Conv1dConfig::new(c_in, c_out, 3)
                    .with_stride(2)
                    .with_padding(PaddingConfig1d::Explicit(1, 1))
                    .init(&device),
                2,
            ),
        ];
        for (conv, stride) in convs {
            let ours = TapConv::from_burn(&conv, stride);
            let probe = random([b, t / stride, c_out], &device);
            let (input, grads_ours, grads_burns) = backward_both(
                [b, t, c_in],
                probe,
                |x| ours.forward(x),
                |x| conv.forward(x),
            );
            let weight = difference(
                ours.weight.val().grad(&grads_ours).unwrap(),
                conv_matrix(conv.weight.val().grad(&grads_burns).unwrap()),
            );
            let bias_gradient = |bias: &Option<Param<Tensor<1>>>, grads: &Gradients| {
                bias.as_ref().unwrap().val().grad(grads).unwrap()
            };
            let bias = difference(
                bias_gradient(&ours.bias, &grads_ours),
                bias_gradient(&conv.bias, &grads_burns),
            );
            assert!(
                input.max(weight).max(bias) < 1e-4,
                "stride {stride}: {input} {weight} {bias}"
            );
        }

        let up = ConvTranspose1dConfig::new([c_in, c_out], 4)
            .with_stride(2)
            .with_padding(1)
            .init(&device);
        let ours = TapConvTranspose::from_burn(&up);
        let (input, grads_ours, grads_burns) = backward_both(
            [b, t, c_in],
            random([b, 2 * t, c_out], &device),
            |x| ours.forward(x),
            |x| up.forward(x),
        );
        let weight = difference(
            ours.weight.val().grad(&grads_ours).unwrap(),
            transpose_taps(up.weight.val().grad(&grads_burns).unwrap()),
        );
        assert!(input.max(weight) < 1e-4, "transposed: {input} {weight}");
    }

    #[test]
    fn group_norm_matches_burns() {
        let device = Device::flex();
        device.seed(8);
        let mut norm = GroupNormConfig::new(4, 16).init(&device);
        // Affine parameters that differ by channel, so a misplaced gamma or beta shows.
        let per_channel = || {
            let values =
                Tensor::<1>::random([16], burn::tensor::Distribution::Normal(0.0, 1.0), &device);
            Some(Param::from_tensor(values))
        };
        norm.gamma = per_channel();
        norm.beta = per_channel();
        let x = random([3, 8, 16], &device).mul_scalar(3.0).add_scalar(1.0);
        let burns = norm.forward(x.clone().swap_dims(1, 2));
        let g = gap(group_norm(&norm, x), burns);
        assert!(g < 1e-4, "{g}");
    }
}
