//! Loading the sentence-transformers `model.safetensors` into [`MiniLm`].

use std::path::Path;

use burn::module::Param;
use burn::nn::{Embedding, LayerNorm, LayerNormConfig};
use burn::prelude::*;
use safetensors::SafeTensors;
use safetensors::tensor::Dtype;

use crate::LanguageError;
use crate::model::{Dense, Layer, MiniLm, MiniLmConfig};

struct Weights<'a> {
    path: &'a Path,
    tensors: SafeTensors<'a>,
    device: &'a Device,
}

impl Weights<'_> {
    fn raw(&self, name: &str, shape: &[usize]) -> Result<Vec<f32>, LanguageError> {
        let bad = |problem: String| LanguageError::Weights {
            path: self.path.to_path_buf(),
            name: name.to_string(),
            problem,
        };
        let view = self.tensors.tensor(name).map_err(|e| bad(e.to_string()))?;
        if view.dtype() != Dtype::F32 {
            return Err(bad(format!("is {:?}, expected F32", view.dtype())));
        }
        if view.shape() != shape {
            return Err(bad(format!(
                "has shape {:?}, expected {shape:?}",
                view.shape()
            )));
        }
        Ok(view
            .data()
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect())
    }

    fn vector(&self, name: &str, n: usize) -> Result<Tensor<1>, LanguageError> {
        Ok(Tensor::from_data(
            TensorData::new(self.raw(name, &[n])?, [n]),
            self.device,
        ))
    }

    fn matrix(&self, name: &str, rows: usize, cols: usize) -> Result<Tensor<2>, LanguageError> {
        Ok(Tensor::from_data(
            TensorData::new(self.raw(name, &[rows, cols])?, [rows, cols]),
            self.device,
        ))
    }

    /// PyTorch stores `[out, in]`; `Dense` keeps that, in two row halves, and its
    /// transpose. Several layers of one input are stacked into one (their outputs side by
    /// side, in the order given): one product instead of several.
    fn linear(&self, prefixes: &[&str], d_in: usize, d_out: usize) -> Result<Dense, LanguageError> {
        let mut out_in = Vec::with_capacity(prefixes.len() * d_out * d_in);
        let mut bias = Vec::with_capacity(prefixes.len() * d_out);
        for prefix in prefixes {
            out_in.extend(self.raw(&format!("{prefix}.weight"), &[d_out, d_in])?);
            bias.extend(self.raw(&format!("{prefix}.bias"), &[d_out])?);
        }
        let d_out = bias.len();
        // Both layouts on the bytes: a transposed view would be a strided matmul operand on
        // every forward pass.
        let mut in_out = vec![0f32; d_in * d_out];
        for o in 0..d_out {
            for i in 0..d_in {
                in_out[i * d_out + o] = out_in[o * d_in + i];
            }
        }
        let top_rows = d_out / 2;
        let bottom = out_in.split_off(top_rows * d_in);
        let tensor = |values: Vec<f32>, shape: [usize; 2]| {
            Tensor::from_data(TensorData::new(values, shape), self.device)
        };
        Ok(Dense {
            in_out: tensor(in_out, [d_in, d_out]),
            out_in_top: tensor(out_in, [top_rows, d_in]),
            out_in_bottom: tensor(bottom, [d_out - top_rows, d_in]),
            bias: Tensor::from_data(TensorData::new(bias, [d_out]), self.device),
        })
    }

    fn layer_norm(&self, prefix: &str, n: usize, eps: f64) -> Result<LayerNorm, LanguageError> {
        let mut norm = LayerNormConfig::new(n).with_epsilon(eps).init(self.device);
        norm.gamma = Param::from_tensor(self.vector(&format!("{prefix}.weight"), n)?);
        norm.beta = Some(Param::from_tensor(
            self.vector(&format!("{prefix}.bias"), n)?,
        ));
        Ok(norm)
    }

    fn embedding(&self, name: &str, rows: usize, cols: usize) -> Result<Embedding, LanguageError> {
        Ok(Embedding {
            weight: Param::from_tensor(self.matrix(name, rows, cols)?),
        })
    }
}

/// Builds the encoder from a sentence-transformers `model.safetensors`.
pub fn load_minilm(
    path: &Path,
    config: &MiniLmConfig,
    device: &Device,
) -> Result<MiniLm, LanguageError> {
    let bytes = std::fs::read(path).map_err(|e| LanguageError::Io {
        path: path.to_path_buf(),
        action: "cannot read",
        source: e,
    })?;
    let tensors = SafeTensors::deserialize(&bytes).map_err(|e| LanguageError::Weights {
        path: path.to_path_buf(),
        name: "*".into(),
        problem: e.to_string(),
    })?;
    let w = Weights {
        path,
        tensors,
        device,
    };
    let (h, eps) = (config.hidden_size, config.layer_norm_eps);
    let token_types = w.matrix("embeddings.token_type_embeddings.weight", 2, h)?;
    let mut layers = Vec::with_capacity(config.n_layers);
    for i in 0..config.n_layers {
        let p = format!("encoder.layer.{i}");
        layers.push(Layer {
            query_key_value: w.linear(
                &[
                    &format!("{p}.attention.self.query"),
                    &format!("{p}.attention.self.key"),
                    &format!("{p}.attention.self.value"),
                ],
                h,
                h,
            )?,
            attention_output: w.linear(&[&format!("{p}.attention.output.dense")], h, h)?,
            attention_norm: w.layer_norm(&format!("{p}.attention.output.LayerNorm"), h, eps)?,
            intermediate: w.linear(
                &[&format!("{p}.intermediate.dense")],
                h,
                config.intermediate_size,
            )?,
            output: w.linear(&[&format!("{p}.output.dense")], config.intermediate_size, h)?,
            output_norm: w.layer_norm(&format!("{p}.output.LayerNorm"), h, eps)?,
        });
    }
    Ok(MiniLm {
        word_embeddings: w.embedding("embeddings.word_embeddings.weight", config.vocab_size, h)?,
        position_embeddings: w.embedding(
            "embeddings.position_embeddings.weight",
            config.max_positions,
            h,
        )?,
        token_type: token_types.narrow(0, 0, 1).reshape([h]),
        embeddings_norm: w.layer_norm("embeddings.LayerNorm", h, eps)?,
        layers,
        n_heads: config.n_heads,
    })
}
