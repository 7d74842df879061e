//! Sizes of this crate's networks from their configurations, without building them: the
//! parameters and the activations a training step keeps for its backward pass, for the
//! memory estimates that refuse a configuration before it allocates
//! ([`diffmorl_core::memory::Footprint`]). Each counts the dominant terms, so it is a
//! lower bound.

use diffmorl_core::memory::product;

/// Weights and biases of an MLP `input → hidden… → output`.
pub fn mlp_parameters(input: usize, hidden: &[usize], output: usize) -> u128 {
    let mut widths = vec![input];
    widths.extend_from_slice(hidden);
    widths.push(output);
    widths.windows(2).fold(0u128, |acc, w| {
        acc.saturating_add(product(&[w[0], w[1]]).saturating_add(w[1] as u128))
    })
}

/// Floats an MLP keeps per training step over `rows` inputs: each hidden layer's
/// pre-activation, activation and (with dropout) mask.
pub fn mlp_activations(rows: usize, hidden: &[usize]) -> u128 {
    hidden
        .iter()
        .fold(0u128, |acc, &h| acc.saturating_add(product(&[rows, h, 3])))
}

/// Weights of `depth` transformer blocks of width `d_model`: attention's four projections
/// (4·d²) and the feed-forward layer of width 4·d (8·d²).
pub fn transformer_parameters(d_model: usize, depth: usize) -> u128 {
    product(&[12, d_model, d_model, depth])
}

/// Floats `depth` transformer blocks keep per training step over `batch` sequences of
/// `tokens` tokens: about 16 activations of width `d_model` per token and block (norms,
/// projections, the 4·d feed-forward layer), and the attention weights of every head.
pub fn transformer_activations(
    batch: usize,
    tokens: usize,
    d_model: usize,
    n_heads: usize,
    depth: usize,
) -> u128 {
    product(&[batch, tokens, d_model, depth, 16])
        .saturating_add(product(&[batch, n_heads, tokens, tokens, depth, 2]))
}

/// Floats the temporal U-Net keeps per training step over `batch` fragments of `horizon`
/// rows: about 16 activations (two residual blocks of convolutions, group norms and
/// activations) per row, channel and level, on the way down and up.
pub fn unet_activations(batch: usize, horizon: usize, dim: usize, dim_mults: &[usize]) -> u128 {
    dim_mults.iter().fold(0u128, |acc, &m| {
        acc.saturating_add(product(&[batch, horizon, dim, m, 16, 2]))
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use tch::nn;

    /// The MLP count is the exact number of variables `Mlp::new` creates.
    #[test]
    fn mlp_parameters_match_the_built_network() {
        let vs = nn::VarStore::new(tch::Device::Cpu);
        let cfg = crate::MlpConfig::new(7, vec![16, 9], 3);
        let _mlp = crate::Mlp::new(&vs.root(), &cfg).unwrap();
        let built: i64 = vs
            .trainable_variables()
            .iter()
            .map(|t| t.numel() as i64)
            .sum();
        assert_eq!(mlp_parameters(7, &[16, 9], 3), built as u128);
    }

    /// The transformer count is below a built GPT-2 stack's (which adds norms and biases)
    /// and within 10 % of it at a realistic width.
    #[test]
    fn transformer_parameters_are_a_close_lower_bound() {
        let vs = nn::VarStore::new(tch::Device::Cpu);
        let _blocks: Vec<_> = (0..3)
            .map(|i| crate::transformer::Gpt2Block::new(vs.root() / format!("b{i}"), 128))
            .collect();
        let built: i64 = vs
            .trainable_variables()
            .iter()
            .map(|t| t.numel() as i64)
            .sum();
        let estimate = transformer_parameters(128, 3);
        assert!(estimate <= built as u128, "{estimate} > {built}");
        assert!(
            estimate as f64 > 0.9 * built as f64,
            "{estimate} vs {built}"
        );
    }

    #[test]
    fn huge_sizes_saturate_instead_of_wrapping() {
        assert_eq!(transformer_parameters(usize::MAX, usize::MAX), u128::MAX);
        assert!(mlp_parameters(3, &[usize::MAX, usize::MAX], 2) > u64::MAX as u128);
        assert!(unet_activations(1_000_000_000, 4, 32, &[1, 2]) > 1 << 40);
    }
}
