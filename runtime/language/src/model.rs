//! all-MiniLM-L6-v2: a 6-layer BERT encoder, mean pooling over the attention mask and L2
//! normalisation, as sentence-transformers computes it. Inference only (no dropout).

use burn::nn::{Embedding, LayerNorm};
use burn::prelude::*;
use burn::tensor::activation::softmax;

/// The architecture's sizes (those of `config.json`).
#[derive(Debug, Clone, PartialEq)]
pub struct MiniLmConfig {
    /// WordPiece vocabulary size.
    pub vocab_size: usize,
    /// Width of every hidden state.
    pub hidden_size: usize,
    /// Transformer layers.
    pub n_layers: usize,
    /// Attention heads per layer.
    pub n_heads: usize,
    /// Width of the feed-forward layer.
    pub intermediate_size: usize,
    /// Longest input the position embeddings cover.
    pub max_positions: usize,
    /// LayerNorm epsilon.
    pub layer_norm_eps: f64,
}

impl Default for MiniLmConfig {
    fn default() -> Self {
        MiniLmConfig {
            vocab_size: 30522,
            hidden_size: 384,
            n_layers: 6,
            n_heads: 12,
            intermediate_size: 1536,
            max_positions: 512,
            layer_norm_eps: 1e-12,
        }
    }
}

/// Token counts up to this go through [`Dense`]'s weight-first products.
pub(crate) const WEIGHT_FIRST_MAX_TOKENS: usize = 64;

/// How a pass multiplies by its weights.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Products {
    /// `x·W[in,out]`: the usual way, faster for batches of many tokens.
    InputFirst,
    /// `W[out,in]·xᵀ`, the weight's two row halves one after the other.
    WeightFirst,
    /// As [`Products::WeightFirst`], the two row halves at the same time
    /// ([`drom_core::parallel::join_halves`]); the same numbers, row for row.
    WeightFirstInHalves,
}

/// A dense layer kept in both layouts. A short request's 42 MB of weights are read once
/// per pass and each used for only a dozen tokens: as the left operand (`W·xᵀ`) gemm
/// streams them through its packing; as the right one (`x·W`) the same product takes
/// about 1.6× longer (9.1 vs 4.6 ms for the 36 products of one pass at 12 tokens,
/// one thread). Large batches are faster the usual way round. The `[out, in]` layout is
/// kept as two row halves so that two cores can each stream one: reading the weights
/// from memory, not arithmetic, bounds a short pass.
#[derive(Module, Debug)]
pub struct Dense {
    /// `[in, out]`.
    pub(crate) in_out: Tensor<2>,
    /// Rows `0..out/2` of `[out, in]`.
    pub(crate) out_in_top: Tensor<2>,
    /// Rows `out/2..out` of `[out, in]`.
    pub(crate) out_in_bottom: Tensor<2>,
    /// `[out]`.
    pub(crate) bias: Tensor<1>,
}

impl Dense {
    /// `[batch, length, in]` → `[batch, length, out]`.
    pub fn forward(&self, x: Tensor<3>, products: Products) -> Tensor<3> {
        let [batch, length, width] = x.dims();
        let out = self.bias.dims()[0];
        let flat = x.reshape([batch * length, width]);
        let product = match products {
            Products::InputFirst => flat.matmul(self.in_out.clone()),
            Products::WeightFirst => {
                let column = flat.transpose();
                let top = self.out_in_top.clone().matmul(column.clone());
                let bottom = self.out_in_bottom.clone().matmul(column);
                Tensor::cat(vec![top, bottom], 0).transpose()
            }
            Products::WeightFirstInHalves => {
                let column = flat.transpose();
                // Owned handles cross to the other thread (a clone shares the buffer).
                let (top, bottom) = (self.out_in_top.clone(), self.out_in_bottom.clone());
                let other_column = column.clone();
                let (top, bottom) = drom_core::parallel::join_halves(
                    move || top.matmul(column),
                    move || bottom.matmul(other_column),
                );
                Tensor::cat(vec![top, bottom], 0).transpose()
            }
        };
        (product + self.bias.clone().unsqueeze()).reshape([batch, length, out])
    }
}

/// GELU with the exact erf, `0.5·x·(1 + erf(x/√2))`, as BERT computes it. On the CPU the
/// erf is the ratio of polynomials Eigen and XLA use for f32 (|x| clamped to 4, where erf
/// is ±1 in f32), which vectorises: burn flex calls libm's scalar `erff` per element, 13%
/// of a batch of 64 sentences. Elsewhere burn's own.
pub fn gelu<const D: usize>(x: Tensor<D>) -> Tensor<D> {
    let device = x.device();
    if device != Device::flex() {
        return burn::tensor::activation::gelu(x);
    }
    let shape = x.shape();
    let mut values = match x.into_data().try_into_vec::<f32>() {
        Ok(values) => values,
        Err(_) => unreachable!("the encoder's activations are f32"),
    };
    for value in &mut values {
        *value = 0.5 * *value * (1.0 + erf(*value * std::f32::consts::FRAC_1_SQRT_2));
    }
    Tensor::from_data(TensorData::new(values, shape), &device)
}

/// erf on f32: an odd polynomial over an even one in x², on x clamped to [−4, 4].
#[allow(clippy::excessive_precision)]
fn erf(x: f32) -> f32 {
    let x = x.clamp(-4.0, 4.0);
    let x2 = x * x;
    let p = [
        -2.72614225801306e-10,
        2.77068142495902e-08,
        -2.10102402082508e-06,
        -5.69250639462346e-05,
        -7.34990630326855e-04,
        -2.95459980854025e-03,
        -1.60960333262415e-02,
    ]
    .iter()
    .fold(0.0f32, |acc, &c| acc * x2 + c);
    let q = [
        -1.45660718464996e-05,
        -2.13374055278905e-04,
        -1.68282697438203e-03,
        -7.37332916720468e-03,
        -1.42647390514189e-02,
    ]
    .iter()
    .fold(0.0f32, |acc, &c| acc * x2 + c);
    x * p / q
}

/// One transformer layer.
#[derive(Module, Debug)]
pub struct Layer {
    /// Query, key and value in one product: `[hidden] → [3 · hidden]`.
    pub(crate) query_key_value: Dense,
    pub(crate) attention_output: Dense,
    pub(crate) attention_norm: LayerNorm,
    pub(crate) intermediate: Dense,
    pub(crate) output: Dense,
    pub(crate) output_norm: LayerNorm,
}

/// The encoder.
#[derive(Module, Debug)]
pub struct MiniLm {
    pub(crate) word_embeddings: Embedding,
    pub(crate) position_embeddings: Embedding,
    /// Row 0 of the token-type table: single sentences use type 0 only.
    pub(crate) token_type: Tensor<1>,
    pub(crate) embeddings_norm: LayerNorm,
    pub(crate) layers: Vec<Layer>,
    pub(crate) n_heads: usize,
}

impl MiniLm {
    /// Sentence embeddings.
    ///
    /// # Shapes
    /// - `input_ids`: `[batch, length]`
    /// - `attention_mask`: `[batch, length]`, 1 for tokens, 0 for padding
    /// - output: `[batch, hidden]`, unit L2 norm per row
    pub fn forward(
        &self,
        input_ids: Tensor<2, Int>,
        attention_mask: Tensor<2>,
        products: Products,
    ) -> Tensor<2> {
        let [batch, length] = input_ids.dims();
        let device = input_ids.device();
        let positions = Tensor::<1, Int>::arange(0..length as i64, &device).reshape([1, length]);
        let hidden = self.word_embeddings.forward(input_ids)
            + self.position_embeddings.forward(positions)
            + self.token_type.clone().reshape([1, 1, -1]);
        let mut x = self.embeddings_norm.forward(hidden); // [batch, length, hidden]
        let width = x.dims()[2];
        let head_width = width / self.n_heads;
        // Padding gets a large negative bias before the softmax: [batch, 1, 1, length].
        let bias = (attention_mask.clone().neg() + 1.0)
            .mul_scalar(-1e9)
            .reshape([batch, 1, 1, length]);
        let scale = 1.0 / (head_width as f64).sqrt();
        for layer in &self.layers {
            let heads = |t: Tensor<3>| {
                t.reshape([batch, length, self.n_heads, head_width])
                    .swap_dims(1, 2)
            }; // [batch, heads, length, head_width]
            let qkv = layer.query_key_value.forward(x.clone(), products);
            let q = heads(qkv.clone().narrow(2, 0, width));
            let k = heads(qkv.clone().narrow(2, width, width));
            let v = heads(qkv.narrow(2, 2 * width, width));
            let scores = q.matmul(k.swap_dims(2, 3)).mul_scalar(scale) + bias.clone(); // [batch, heads, length, length]
            let context = softmax(scores, 3)
                .matmul(v)
                .swap_dims(1, 2)
                .reshape([batch, length, width]);
            x = layer
                .attention_norm
                .forward(layer.attention_output.forward(context, products) + x);
            let inner = gelu(layer.intermediate.forward(x.clone(), products));
            x = layer
                .output_norm
                .forward(layer.output.forward(inner, products) + x);
        }
        let mask = attention_mask.reshape([batch, length, 1]);
        let summed = (x * mask.clone()).sum_dim(1).reshape([batch, width]);
        let counts = mask.sum_dim(1).reshape([batch, 1]).clamp_min(1e-9);
        let mean = summed / counts;
        let norm = mean
            .clone()
            .powi_scalar(2)
            .sum_dim(1)
            .sqrt()
            .clamp_min(1e-12); // [batch, 1]
        mean / norm
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::Distribution;

    #[test]
    fn polynomial_erf_gelu_is_libms() {
        let device = Device::flex();
        let x = Tensor::<1>::from_data(
            TensorData::new(
                (0..4001).map(|i| -10.0 + i as f32 * 0.005).collect(),
                [4001],
            ),
            &device,
        );
        let ours = gelu(x.clone()).into_data().try_into_vec::<f32>().unwrap();
        let libm = burn::tensor::activation::gelu(x)
            .into_data()
            .try_into_vec::<f32>()
            .unwrap();
        for (i, (a, b)) in ours.iter().zip(&libm).enumerate() {
            let x = -10.0 + i as f32 * 0.005;
            assert!(
                (a - b).abs() <= 1e-6 * (1.0 + b.abs()),
                "gelu({x}): {a} against libm's {b}"
            );
        }
    }

    #[test]
    fn the_three_ways_of_multiplying_give_the_same_layer() {
        let device = Device::flex();
        let (d_in, d_out) = (24, 37); // odd: the halves differ in size
        let out_in = Tensor::<2>::random([d_out, d_in], Distribution::Normal(0.0, 1.0), &device);
        let dense = Dense {
            in_out: out_in.clone().transpose(),
            out_in_top: out_in.clone().narrow(0, 0, d_out / 2),
            out_in_bottom: out_in.clone().narrow(0, d_out / 2, d_out - d_out / 2),
            bias: Tensor::random([d_out], Distribution::Normal(0.0, 1.0), &device),
        };
        let x = Tensor::<3>::random([2, 5, d_in], Distribution::Normal(0.0, 1.0), &device);
        let reference = dense.forward(x.clone(), Products::InputFirst);
        assert_eq!(reference.dims(), [2, 5, d_out]);
        for products in [Products::WeightFirst, Products::WeightFirstInHalves] {
            let got = dense.forward(x.clone(), products);
            let gap: f32 = (got - reference.clone()).abs().max().into_scalar();
            assert!(gap < 1e-4, "{products:?}: differs by {gap}");
        }
        let in_halves = drom_core::parallel::in_first_half(|| {
            dense.forward(x.clone(), Products::WeightFirstInHalves)
        });
        let one_after_the_other = dense.forward(x, Products::WeightFirst);
        assert_eq!(
            in_halves.into_data().as_slice::<f32>().unwrap(),
            one_after_the_other.into_data().as_slice::<f32>().unwrap(),
            "halves at once and one after the other are the same numbers"
        );
    }
}
