//! all-MiniLM-L6-v2: a 6-layer BERT encoder, mean pooling over the attention mask and L2
//! normalisation, as sentence-transformers computes it. Inference only (no dropout).

use burn::nn::{Embedding, LayerNorm};
use burn::prelude::*;
use burn::tensor::activation::{gelu, softmax};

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

/// Token counts up to this go through [`Dense`]'s weight-first product, on one thread.
pub(crate) const WEIGHT_FIRST_MAX_TOKENS: usize = 64;

/// A dense layer kept in both layouts. A short request's 42 MB of weights are read once
/// per pass and each used for only a dozen tokens: as the left operand (`W·xᵀ`) gemm
/// streams them through its packing; as the right one (`x·W`) the same product takes
/// about 1.6× longer (9.1 vs 4.6 ms for the 36 products of one pass at 12 tokens,
/// one thread). Large batches are faster the usual way round.
#[derive(Module, Debug)]
pub struct Dense {
    /// `[in, out]`.
    pub(crate) in_out: Tensor<2>,
    /// `[out, in]`.
    pub(crate) out_in: Tensor<2>,
    /// `[out]`.
    pub(crate) bias: Tensor<1>,
}

impl Dense {
    /// `[batch, length, in]` → `[batch, length, out]`.
    pub fn forward(&self, x: Tensor<3>) -> Tensor<3> {
        let [batch, length, width] = x.dims();
        let out = self.bias.dims()[0];
        let flat = x.reshape([batch * length, width]);
        let product = if batch * length <= WEIGHT_FIRST_MAX_TOKENS {
            self.out_in.clone().matmul(flat.transpose()).transpose()
        } else {
            flat.matmul(self.in_out.clone())
        };
        (product + self.bias.clone().unsqueeze()).reshape([batch, length, out])
    }
}

/// One transformer layer.
#[derive(Module, Debug)]
pub struct Layer {
    pub(crate) query: Dense,
    pub(crate) key: Dense,
    pub(crate) value: Dense,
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
    pub fn forward(&self, input_ids: Tensor<2, Int>, attention_mask: Tensor<2>) -> Tensor<2> {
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
            let q = heads(layer.query.forward(x.clone()));
            let k = heads(layer.key.forward(x.clone()));
            let v = heads(layer.value.forward(x.clone()));
            let scores = q.matmul(k.swap_dims(2, 3)).mul_scalar(scale) + bias.clone(); // [batch, heads, length, length]
            let context = softmax(scores, 3)
                .matmul(v)
                .swap_dims(1, 2)
                .reshape([batch, length, width]);
            x = layer
                .attention_norm
                .forward(layer.attention_output.forward(context) + x);
            let inner = gelu(layer.intermediate.forward(x.clone()));
            x = layer.output_norm.forward(layer.output.forward(inner) + x);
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
