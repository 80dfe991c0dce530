//! MPD's temporal U-Net (Carvalho et al.) with cross-attention on context tokens at every
//! level and in the middle: residual temporal blocks (convolution → GroupNorm → Mish) with the
//! diffusion-step embedding added in each, strided-conv downsampling, transposed-conv
//! upsampling with skip connections, and a final conv to the waypoint width.
//!
//! Context tokens: the language embedding (projected) and one token per object slot
//! (position + yaw as sin/cos, projected, plus a learned slot embedding so the model
//! knows which role each object plays). Absent objects are masked out of attention.

use crate::channels_last::{self, TapConv, TapConvTranspose};
use crate::config::UnetConfig;
use crate::parallel;
use burn::module::Param;
use burn::nn::attention::{CrossAttention, CrossAttentionConfig};
use burn::nn::{GroupNorm, GroupNormConfig, LayerNorm, LayerNormConfig, Linear, LinearConfig};
use burn::prelude::*;

/// Mish, `x·tanh(softplus(x))`, with one exponential: `tanh(ln(1 + eˣ)) = n / (n + 2)` with
/// `n = eˣ(eˣ + 2)`. burn's `mish` takes an exp, a log1p and a tanh per element, which were a
/// quarter of a forward pass on the CPU.
pub fn mish<const D: usize>(x: Tensor<D>) -> Tensor<D> {
    // Past 20, n / (n + 2) is 1 in f32; the clamp keeps n finite.
    let e = x.clone().clamp_max(20.0).exp();
    let n = e.clone() * e.add_scalar(2.0);
    x * n.clone() / n.add_scalar(2.0)
}

/// Features per object token before projection: x, y, z (normalised), sin yaw, cos yaw.
pub const OBJECT_FEATURES: usize = 5;

/// What the denoiser is conditioned on, batched.
#[derive(Clone, Debug)]
pub struct Conditioning {
    /// `[B, language_dim]`.
    pub language: Tensor<2>,
    /// `[B, max_objects, OBJECT_FEATURES]`.
    pub objects: Tensor<3>,
    /// `[B, max_objects]`, true where the slot holds no object.
    pub object_absent: Tensor<2, Bool>,
}

#[derive(Module, Debug)]
struct ConvBlock {
    conv: TapConv,
    norm: GroupNorm,
}

impl ConvBlock {
    fn new(c_in: usize, c_out: usize, kernel: usize, groups: usize, device: &Device) -> Self {
        ConvBlock {
            conv: TapConv::same(c_in, c_out, kernel, device),
            norm: GroupNormConfig::new(groups, c_out).init(device),
        }
    }

    /// `x: [B, T, C_in]` → `[B, T, C_out]`.
    fn forward(&self, x: Tensor<3>) -> Tensor<3> {
        mish(channels_last::group_norm(&self.norm, self.conv.forward(x)))
    }
}

#[derive(Module, Debug)]
struct ResidualBlock {
    block1: ConvBlock,
    block2: ConvBlock,
    time: Linear,
    residual: Option<TapConv>,
}

impl ResidualBlock {
    fn new(c_in: usize, c_out: usize, time_dim: usize, cfg: &UnetConfig, device: &Device) -> Self {
        ResidualBlock {
            block1: ConvBlock::new(c_in, c_out, cfg.kernel_size, cfg.norm_groups, device),
            block2: ConvBlock::new(c_out, c_out, cfg.kernel_size, cfg.norm_groups, device),
            time: LinearConfig::new(time_dim, c_out).init(device),
            residual: (c_in != c_out).then(|| TapConv::same(c_in, c_out, 1, device)),
        }
    }

    /// `x: [B, T, C_in]`, `time: [B, time_dim]` (already through Mish).
    fn forward(&self, x: Tensor<3>, time: Tensor<2>) -> Tensor<3> {
        let h = self.block1.forward(x.clone()) + self.time.forward(time).unsqueeze_dim::<3>(1);
        let h = self.block2.forward(h);
        let skip = match &self.residual {
            Some(conv) => conv.forward(x),
            None => x,
        };
        h + skip
    }
}

/// Pre-norm cross-attention over the time axis with a residual connection.
#[derive(Module, Debug)]
struct ContextAttention {
    norm: LayerNorm,
    attention: CrossAttention,
}

impl ContextAttention {
    fn new(channels: usize, cfg: &UnetConfig, device: &Device) -> Self {
        ContextAttention {
            norm: LayerNormConfig::new(channels).init(device),
            attention: CrossAttentionConfig::new(
                channels,
                cfg.context_dim,
                cfg.attention_heads,
                cfg.attention_heads,
                cfg.attention_head_dim,
            )
            .with_dropout(0.0)
            .init(device),
        }
    }

    /// `x: [B, T, C]`.
    fn forward(&self, x: Tensor<3>, context: Tensor<3>, mask: Tensor<2, Bool>) -> Tensor<3> {
        let attended = self
            .attention
            .forward(self.norm.forward(x.clone()), context, Some(mask));
        x + attended
    }
}

#[derive(Module, Debug)]
struct DownLevel {
    res1: ResidualBlock,
    res2: ResidualBlock,
    attention: ContextAttention,
    down: Option<TapConv>,
}

#[derive(Module, Debug)]
struct UpLevel {
    res1: ResidualBlock,
    res2: ResidualBlock,
    attention: ContextAttention,
    up: TapConvTranspose,
}

#[derive(Module, Debug)]
pub struct TemporalUnet {
    time_in: Linear,
    time_out: Linear,
    language: Linear,
    object_in: Linear,
    object_out: Linear,
    /// `[1 + max_objects, context_dim]`: token-type embedding (language, slot 0, slot 1, …).
    token_type: Param<Tensor<2>>,
    downs: Vec<DownLevel>,
    mid1: ResidualBlock,
    mid_attention: ContextAttention,
    mid2: ResidualBlock,
    ups: Vec<UpLevel>,
    final_block: ConvBlock,
    final_conv: TapConv,
}

impl TemporalUnet {
    pub fn new(cfg: &UnetConfig, device: &Device) -> TemporalUnet {
        let base = cfg.base_channels;
        let time_dim = base;
        let channels = cfg.level_channels();
        let levels = channels.len();
        let mut downs = Vec::with_capacity(levels);
        let mut c_prev = cfg.state_dim;
        for (i, &c) in channels.iter().enumerate() {
            let last = i + 1 == levels;
            downs.push(DownLevel {
                res1: ResidualBlock::new(c_prev, c, time_dim, cfg, device),
                res2: ResidualBlock::new(c, c, time_dim, cfg, device),
                attention: ContextAttention::new(c, cfg, device),
                down: (!last).then(|| TapConv::down(c, device)),
            });
            c_prev = c;
        }
        let c_mid = *channels.last().unwrap_or(&base);
        let mut ups = Vec::with_capacity(levels - 1);
        // Diffuser/MPD layout: each up level joins the deeper features with the skip of the
        // same resolution, halves the channels and upsamples; the first level's skip is unused.
        for i in (1..levels).rev() {
            let (c_in, c_out) = (channels[i - 1], channels[i]);
            ups.push(UpLevel {
                res1: ResidualBlock::new(c_out * 2, c_in, time_dim, cfg, device),
                res2: ResidualBlock::new(c_in, c_in, time_dim, cfg, device),
                attention: ContextAttention::new(c_in, cfg, device),
                up: TapConvTranspose::up(c_in, device),
            });
        }
        let token_type = Tensor::<2>::random(
            [1 + cfg.max_objects, cfg.context_dim],
            burn::tensor::Distribution::Normal(0.0, 0.02),
            device,
        );
        TemporalUnet {
            time_in: LinearConfig::new(time_dim, time_dim * 4).init(device),
            time_out: LinearConfig::new(time_dim * 4, time_dim).init(device),
            language: LinearConfig::new(cfg.language_dim, cfg.context_dim).init(device),
            object_in: LinearConfig::new(OBJECT_FEATURES, cfg.context_dim).init(device),
            object_out: LinearConfig::new(cfg.context_dim, cfg.context_dim).init(device),
            token_type: Param::from_tensor(token_type),
            downs,
            mid1: ResidualBlock::new(c_mid, c_mid, time_dim, cfg, device),
            mid_attention: ContextAttention::new(c_mid, cfg, device),
            mid2: ResidualBlock::new(c_mid, c_mid, time_dim, cfg, device),
            ups,
            final_block: ConvBlock::new(
                channels[0],
                channels[0],
                cfg.kernel_size,
                cfg.norm_groups,
                device,
            ),
            final_conv: TapConv::same(channels[0], cfg.state_dim, 1, device),
        }
    }

    /// Context tokens `[B, 1 + K, context_dim]` and their mask `[B, 1 + K]`.
    pub fn context(&self, cond: &Conditioning) -> (Tensor<3>, Tensor<2, Bool>) {
        let [batch, _] = cond.language.dims();
        let language = self
            .language
            .forward(cond.language.clone())
            .unsqueeze_dim::<3>(1);
        let objects = self
            .object_out
            .forward(mish(self.object_in.forward(cond.objects.clone())));
        let tokens =
            Tensor::cat(vec![language, objects], 1) + self.token_type.val().unsqueeze_dim::<3>(0);
        let device = cond.language.device();
        let present =
            Tensor::<2, Bool>::from_data(TensorData::new(vec![false; batch], [batch, 1]), &device);
        let mask = Tensor::cat(vec![present, cond.object_absent.clone()], 1);
        (tokens, mask)
    }

    /// Predicted noise `[B, H, state_dim]` for noisy trajectories `x: [B, H, state_dim]` at
    /// diffusion steps `t_embedding: [B, base_channels]` (see [`timestep_embedding`]).
    pub fn forward(&self, x: Tensor<3>, t_embedding: Tensor<2>, cond: &Conditioning) -> Tensor<3> {
        let (context, mask) = self.context(cond);
        self.forward_with_context(x, t_embedding, context, mask)
    }

    /// As [`forward`](Self::forward) with precomputed context tokens (constant while sampling).
    ///
    /// Without autodiff on the CPU, the batch's two halves run at the same time (see
    /// [`parallel`](crate::parallel)); training cuts its batches itself, around `backward`.
    pub fn forward_with_context(
        &self,
        x: Tensor<3>,
        t_embedding: Tensor<2>,
        context: Tensor<3>,
        mask: Tensor<2, Bool>,
    ) -> Tensor<3> {
        let device = x.device();
        let cut = if device.is_autodiff() {
            None
        } else {
            parallel::split_point(x.dims()[0], &device)
        };
        let Some(at) = cut else {
            return self.forward_batch(x, t_embedding, context, mask);
        };
        let (x_a, x_b) = parallel::halves(x, at);
        let (t_a, t_b) = parallel::halves(t_embedding, at);
        let (c_a, c_b) = parallel::halves(context, at);
        let (m_a, m_b) = parallel::bool_halves(mask, at);
        let (a, b) = parallel::join(
            || self.forward_batch(x_a, t_a, c_a, m_a),
            || self.forward_batch(x_b, t_b, c_b, m_b),
        );
        Tensor::cat(vec![a, b], 0)
    }

    fn forward_batch(
        &self,
        x: Tensor<3>,
        t_embedding: Tensor<2>,
        context: Tensor<3>,
        mask: Tensor<2, Bool>,
    ) -> Tensor<3> {
        let time = self
            .time_out
            .forward(mish(self.time_in.forward(t_embedding)));
        let time = mish(time);
        // Channels-last throughout (`[B, T, C]`, as the waypoints come): see `channels_last`.
        let mut h = x;
        let mut skips = Vec::with_capacity(self.downs.len());
        for (i, level) in self.downs.iter().enumerate() {
            h = level.res1.forward(h, time.clone());
            h = level.res2.forward(h, time.clone());
            h = level.attention.forward(h, context.clone(), mask.clone());
            if i > 0 {
                skips.push(h.clone());
            }
            if let Some(down) = &level.down {
                h = down.forward(h);
            }
        }
        h = self.mid1.forward(h, time.clone());
        h = self.mid_attention.forward(h, context.clone(), mask.clone());
        h = self.mid2.forward(h, time.clone());
        for level in &self.ups {
            if let Some(skip) = skips.pop() {
                h = Tensor::cat(vec![h, skip], 2);
            }
            h = level.res1.forward(h, time.clone());
            h = level.res2.forward(h, time.clone());
            h = level.attention.forward(h, context.clone(), mask.clone());
            h = level.up.forward(h);
        }
        self.final_conv.forward(self.final_block.forward(h))
    }

    pub fn parameter_count(&self) -> usize {
        self.num_params()
    }
}

/// MPD's sinusoidal step embedding, `[len(steps), dim]`, computed on the host.
pub fn timestep_embedding(steps: &[usize], dim: usize, device: &Device) -> Tensor<2> {
    let half = dim / 2;
    let scale = (10_000f32).ln() / (half.saturating_sub(1)).max(1) as f32;
    let mut data = Vec::with_capacity(steps.len() * dim);
    for &t in steps {
        let t = t as f32;
        for i in 0..half {
            data.push((t * (-(i as f32) * scale).exp()).sin());
        }
        for i in 0..half {
            data.push((t * (-(i as f32) * scale).exp()).cos());
        }
        data.resize(data.len() + (dim - 2 * half), 0.0);
    }
    Tensor::<2>::from_data(TensorData::new(data, [steps.len(), dim]), device)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;

    #[test]
    fn one_exponential_mish_is_mish() {
        let xs: Vec<f32> = (-400..=400).map(|i| i as f32 * 0.1).collect();
        let device = Device::flex();
        let n = xs.len();
        let fast = mish(Tensor::<1>::from_data(
            TensorData::new(xs.clone(), [n]),
            &device,
        ))
        .into_data()
        .try_to_vec::<f32>()
        .unwrap();
        for (&x, &y) in xs.iter().zip(&fast) {
            let reference = x as f64 * (x as f64).exp().ln_1p().tanh();
            assert!(
                (y as f64 - reference).abs() <= 1e-6 * (1.0 + reference.abs()),
                "mish({x}) = {y}, expected {reference}"
            );
        }
    }

    #[test]
    fn a_batch_cut_in_halves_gives_what_each_item_gives_alone() {
        let config = crate::config::UnetConfig::tiny();
        let device = Device::flex();
        device.seed(2);
        let model = TemporalUnet::new(&config, &device);
        let b = 5;
        let random = |shape: [usize; 3]| {
            Tensor::<3>::random(shape, burn::tensor::Distribution::Normal(0.0, 1.0), &device)
        };
        let x = random([b, config.horizon, config.state_dim]);
        let cond = Conditioning {
            language: random([b, 1, config.language_dim]).reshape([b, config.language_dim]),
            objects: random([b, config.max_objects, OBJECT_FEATURES]),
            object_absent: Tensor::<2, Bool>::from_data(
                TensorData::new(
                    (0..b * config.max_objects).map(|i| i % 2 == 1).collect(),
                    [b, config.max_objects],
                ),
                &device,
            ),
        };
        let steps: Vec<usize> = (0..b).map(|i| 10 * i).collect();
        let t = timestep_embedding(&steps, config.base_channels, &device);
        assert_eq!(parallel::split_point(b, &device), Some(3));
        let batched = model.forward(x.clone(), t.clone(), &cond);
        for i in 0..b {
            let one = |t: Tensor<3>| t.narrow(0, i, 1);
            let alone = model.forward(
                one(x.clone()),
                t.clone().narrow(0, i, 1),
                &Conditioning {
                    language: cond.language.clone().narrow(0, i, 1),
                    objects: one(cond.objects.clone()),
                    object_absent: cond.object_absent.clone().narrow(0, i, 1),
                },
            );
            let gap: f32 = (batched.clone().narrow(0, i, 1) - alone)
                .abs()
                .max()
                .into_scalar();
            assert!(gap < 1e-4, "item {i} differs by {gap}");
        }
    }
}
