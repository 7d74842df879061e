//! The networks of MODULI: CleanDiffuser's `DiT1d` ([`diffmorl_nets::dit`]) under its
//! `EmbMLPCondition` on [ω, value] ([`ConditionMlp`]), and the inverse dynamics
//! ([`diffmorl_nets::inverse_dynamics`]).
//!
//! The condition MLP keeps PyTorch's default initialisation. Variables: the planner's
//! `condition.mlp.{0,2}.*` and `diffusion.*` (the DiT's names, see
//! [`diffmorl_nets::dit`]).

pub use diffmorl_nets::dit::{ConditionedDit, Dit1d, DitConfig};
use diffmorl_nets::init::torch_linear;
pub use diffmorl_nets::inverse_dynamics::InvDynamics;
use diffmorl_nets::{Condition, ConditionEncoder};
use tch::nn;
use tch::{Kind, Tensor};

/// MODULI's `EmbMLPCondition(2·n_obj, emb_dim, [hidden], SiLU)`: Linear → SiLU → Linear
/// on `[ω, value]`, multiplied by the condition mask (0 = the null condition, whose
/// embedding is all zeros, as CleanDiffuser's label dropout).
#[derive(Debug)]
pub struct ConditionMlp {
    lin0: nn::Linear,
    lin2: nn::Linear,
}

impl ConditionMlp {
    /// Creates `mlp.0` and `mlp.2` under `p`.
    pub fn new(p: &nn::Path, n_objectives: i64, hidden: i64, emb_dim: i64) -> Self {
        let mlp = p / "mlp";
        Self {
            lin0: torch_linear(&mlp / 0, 2 * n_objectives, hidden),
            lin2: torch_linear(&mlp / 2, hidden, emb_dim),
        }
    }
}

impl ConditionEncoder for ConditionMlp {
    fn dim(&self) -> i64 {
        self.lin2.ws.size()[0]
    }

    /// The embedding `[B, emb_dim]` of `cond`: MLP([ω, value]) · mask. The value is
    /// carried in [`Condition::value`] (MODULI's value label, not ω ⊙ R), and
    /// `value_mask` = 0 drops ω together with the value: unlike DiffMORL, whose null
    /// condition keeps ω, MODULI's unconditional model knows neither.
    fn embed(&self, cond: &Condition) -> Tensor {
        let input = Tensor::cat(&[&cond.preference, &cond.value], 1);
        let e = input.apply(&self.lin0).silu().apply(&self.lin2);
        e * cond.value_mask.to_kind(Kind::Float).unsqueeze(1)
    }
}

/// The planner: condition MLP + DiT1d over state sequences, predicting the clean
/// fragment x₀ as MODULI does (`predict_noise=False`): the parts library's
/// [`ConditionedDit`] with MODULI's encoder. There is no dropout anywhere (MODULI's DiT
/// dropout is 0), so training and planning share one forward pass; the MODULI diffusion
/// process ([`Prediction::Sample`](diffmorl_diffusion::Prediction)) takes its output as
/// x̂₀.
pub type PlannerNet = ConditionedDit<ConditionMlp>;

/// MODULI's planner under `p`: `condition.*` and `diffusion.*`.
pub fn planner_net(
    p: &nn::Path,
    dit: DitConfig,
    n_objectives: i64,
    cond_hidden: i64,
) -> PlannerNet {
    let condition = ConditionMlp::new(&(p / "condition"), n_objectives, cond_hidden, dit.emb_dim);
    ConditionedDit::new(p, dit, condition)
}

#[cfg(test)]
mod tests {
    use super::*;
    use diffmorl_nets::Denoiser;
    use tch::{Device, Kind};

    fn cfg() -> DitConfig {
        DitConfig {
            x_dim: 3,
            emb_dim: 8,
            d_model: 16,
            n_heads: 4,
            depth: 2,
        }
    }

    #[test]
    fn fresh_dit_predicts_zero_and_names_are_pytorch_s() {
        let vs = nn::VarStore::new(Device::Cpu);
        let net = planner_net(&vs.root(), cfg(), 2, 8);
        let x = Tensor::randn([2, 5, 3], (Kind::Float, Device::Cpu));
        let t = Tensor::from_slice(&[0i64, 7]);
        let cond = Condition {
            extra: Vec::new(),
            preference: Tensor::from_slice2(&[[0.2f32, 0.8], [0.5, 0.5]]),
            value: Tensor::ones([2, 2], (Kind::Float, Device::Cpu)),
            value_mask: Tensor::from_slice(&[1.0f32, 0.0]),
        };
        let y = net.denoise(&x, &t, &cond, false);
        assert_eq!(y.size(), [2, 5, 3]);
        assert_eq!(y.abs().max().double_value(&[]), 0.0);
        let names = vs.variables();
        for n in [
            "diffusion.x_proj.weight",
            "diffusion.map_emb.2.bias",
            "diffusion.blocks.1.attn.in_proj_weight",
            "diffusion.blocks.0.attn.out_proj.weight",
            "diffusion.blocks.0.mlp.3.weight",
            "diffusion.blocks.0.adaLN_modulation.1.weight",
            "diffusion.final_layer.linear.bias",
            "condition.mlp.2.weight",
        ] {
            assert!(names.contains_key(n), "{n} missing: {:?}", names.keys());
        }
        // The null condition embeds to zeros; a real one does not.
        let e = net.condition.embed(&cond);
        assert_eq!(e.get(1).abs().sum(Kind::Float).double_value(&[]), 0.0);
        assert!(e.get(0).abs().sum(Kind::Float).double_value(&[]) > 0.0);
    }
}
