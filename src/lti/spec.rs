//! Serialisable descriptions of blocks and loops: the JSON contract of the
//! CLI (`{"loop": {"blocks": [...]}}`), converted to validated models with
//! errors that carry the full field path (`loop.blocks[2].tf.den: ...`).

use serde::{Deserialize, Serialize};

use super::{
    c2d, Block, Delay, DiscreteBlock, DiscreteLoop, Discretization, OpenLoop, PitchOutput,
    ShortPeriod, StateSpace, TransferFunction, Zpk,
};
use crate::error::{Error, Result};

/// One block, externally tagged: `{"tf": {...}}`, `{"delay": 0.02}`, …
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum BlockSpec {
    /// Transfer function num(s)/den(s).
    Tf {
        /// Numerator, descending coefficients.
        num: Vec<f64>,
        /// Denominator, descending coefficients.
        den: Vec<f64>,
    },
    /// Zeros and poles, each `{"re": .., "im": ..}` (as the proto's
    /// `Complex`) or `[re, im]`; written as objects.
    Zpk {
        /// Zeros, rad/s (conjugates included).
        #[serde(default, with = "complex_list")]
        zeros: Vec<[f64; 2]>,
        /// Poles, rad/s (conjugates included).
        #[serde(default, with = "complex_list")]
        poles: Vec<[f64; 2]>,
        /// Gain k of k·Π(s − zᵢ)/Π(s − pᵢ).
        gain: f64,
    },
    /// SISO state space; `d` may be omitted (zero).
    Ss {
        /// A, n × n, row by row.
        a: Vec<Vec<f64>>,
        /// B, n × 1.
        b: Vec<Vec<f64>>,
        /// C, 1 × n.
        c: Vec<Vec<f64>>,
        /// D, 1 × 1, or empty for zero.
        #[serde(default)]
        d: Vec<Vec<f64>>,
    },
    /// Pure delay, seconds.
    Delay(f64),
    /// The paper's Eq. 9.
    ShortPeriod(ShortPeriodSpec),
    /// Transfer function num(z)/den(z) with sample time `dt` s (causal:
    /// deg num ≤ deg den).
    Dtf {
        /// Numerator, descending powers of z.
        num: Vec<f64>,
        /// Denominator, descending powers of z.
        den: Vec<f64>,
        /// Sample time, s.
        dt: f64,
    },
    /// SISO state space `x[k+1] = A x[k] + B u[k]`, `y[k] = C x[k] + D u[k]`;
    /// `d` may be omitted (zero).
    Dss {
        /// A, n × n, row by row.
        a: Vec<Vec<f64>>,
        /// B, n × 1.
        b: Vec<Vec<f64>>,
        /// C, 1 × n.
        c: Vec<Vec<f64>>,
        /// D, 1 × 1, or empty for zero.
        #[serde(default)]
        d: Vec<Vec<f64>>,
        /// Sample time, s.
        dt: f64,
    },
    /// Continuous blocks in series (delays included) sampled every `dt` s.
    C2d(C2dSpec),
}

/// `{"c2d": {"dt", "method"?, "prewarp"?, "blocks"}}`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct C2dSpec {
    /// Sample time, s.
    pub dt: f64,
    /// `"zoh"` (default) or `"tustin"`.
    #[serde(default)]
    pub method: C2dMethod,
    /// Tustin only: the frequency, rad/s, where the sampled response is
    /// made exact (0 < prewarp < π/dt).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub prewarp: Option<f64>,
    /// The continuous blocks sampled together.
    pub blocks: Vec<BlockSpec>,
}

/// How `c2d` samples.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum C2dMethod {
    /// Exact zero-order hold (a fractional delay by the modified z-transform).
    #[default]
    #[serde(alias = "C2D_METHOD_ZOH")]
    Zoh,
    /// Tustin's bilinear map, optionally prewarped.
    #[serde(alias = "C2D_METHOD_TUSTIN")]
    Tustin,
}

/// Complex numbers in JSON: read as `{"re", "im"}` objects (protobuf's JSON
/// mapping of `waterbed.v1.Complex`) or `[re, im]` pairs, written as objects.
mod complex_list {
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    #[derive(Serialize, Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Object {
        #[serde(default)]
        re: f64,
        #[serde(default)]
        im: f64,
    }

    #[derive(Deserialize)]
    #[serde(untagged)]
    enum Either {
        Pair([f64; 2]),
        Object(Object),
    }

    pub fn serialize<S: Serializer>(v: &[[f64; 2]], s: S) -> Result<S::Ok, S::Error> {
        s.collect_seq(v.iter().map(|z| Object { re: z[0], im: z[1] }))
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<[f64; 2]>, D::Error> {
        let list = Vec::<Either>::deserialize(d)?;
        Ok(list
            .into_iter()
            .map(|z| match z {
                Either::Pair(p) => p,
                Either::Object(o) => [o.re, o.im],
            })
            .collect())
    }
}

/// Short-period derivatives (Eq. 9) and the output.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ShortPeriodSpec {
    /// Z_α, 1/s.
    pub z_alpha: f64,
    /// Z_q, dimensionless (default 0).
    #[serde(default)]
    pub z_q: f64,
    /// M_α, 1/s² (positive destabilises).
    pub m_alpha: f64,
    /// M_q, 1/s.
    pub m_q: f64,
    /// Z_δ, 1/s (default 0).
    #[serde(default)]
    pub z_delta: f64,
    /// M_δ, 1/s².
    pub m_delta: f64,
    /// `"q"` (pitch rate, default) or `"alpha"`.
    #[serde(default)]
    pub output: OutputSpec,
}

/// Output of the short-period model.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum OutputSpec {
    /// Pitch rate q (`"q"`).
    #[default]
    #[serde(alias = "PITCH_OUTPUT_Q")]
    Q,
    /// Angle of attack α (`"alpha"`).
    #[serde(alias = "PITCH_OUTPUT_ALPHA")]
    Alpha,
}

/// Blocks in series.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LoopSpec {
    /// The blocks, in series order.
    pub blocks: Vec<BlockSpec>,
}

impl BlockSpec {
    /// The validated block; errors carry paths relative to the block.
    pub fn to_block(&self) -> Result<Block> {
        Ok(match self {
            BlockSpec::Tf { num, den } => Block::Tf(TransferFunction::new(num, den)?),
            BlockSpec::Zpk { zeros, poles, gain } => Block::Zpk(Zpk::new(zeros, poles, *gain)?),
            BlockSpec::Ss { a, b, c, d } => Block::Ss(StateSpace::new(a, b, c, d)?),
            BlockSpec::Delay(t) => Block::Delay(Delay::new(*t)?),
            BlockSpec::ShortPeriod(sp) => Block::Ss(
                ShortPeriod {
                    z_alpha: sp.z_alpha,
                    z_q: sp.z_q,
                    m_alpha: sp.m_alpha,
                    m_q: sp.m_q,
                    z_delta: sp.z_delta,
                    m_delta: sp.m_delta,
                    output: match sp.output {
                        OutputSpec::Q => PitchOutput::Q,
                        OutputSpec::Alpha => PitchOutput::Alpha,
                    },
                }
                .to_state_space()?,
            ),
            BlockSpec::Dtf { .. } | BlockSpec::Dss { .. } | BlockSpec::C2d(_) => {
                return Err(Error::precondition(
                    self.kind(),
                    "a discrete block in a continuous loop: a loop is continuous or discrete, \
                     never a mix (sample the continuous blocks with c2d; discrete loops are \
                     analysed by the analyze job, not yet designed)",
                ))
            }
        })
    }

    /// The JSON tag of the block: `tf`, `dtf`, `c2d`, …
    pub fn kind(&self) -> &'static str {
        match self {
            BlockSpec::Tf { .. } => "tf",
            BlockSpec::Zpk { .. } => "zpk",
            BlockSpec::Ss { .. } => "ss",
            BlockSpec::Delay(_) => "delay",
            BlockSpec::ShortPeriod(_) => "short_period",
            BlockSpec::Dtf { .. } => "dtf",
            BlockSpec::Dss { .. } => "dss",
            BlockSpec::C2d(_) => "c2d",
        }
    }

    /// Whether the block is in z (`dtf`, `dss`, `c2d`).
    pub fn is_discrete(&self) -> bool {
        matches!(
            self,
            BlockSpec::Dtf { .. } | BlockSpec::Dss { .. } | BlockSpec::C2d(_)
        )
    }

    /// The validated discrete block; errors carry paths relative to the
    /// block, and a continuous block is refused.
    pub fn to_discrete_block(&self) -> Result<DiscreteBlock> {
        match self {
            BlockSpec::Dtf { num, den, dt } => DiscreteBlock::tf(num, den, *dt),
            BlockSpec::Dss { a, b, c, d, dt } => DiscreteBlock::ss(a, b, c, d, *dt),
            BlockSpec::C2d(spec) => spec.to_discrete_block().map_err(|e| e.within("c2d")),
            other => Err(Error::precondition(
                other.kind(),
                "a continuous block in a discrete loop: a loop is continuous or discrete, \
                 never a mix; sample it with {\"c2d\": {\"dt\", \"blocks\": [...]}}",
            )),
        }
    }
}

impl C2dSpec {
    /// The sampled block; errors name `dt`, `method`, `prewarp` or
    /// `blocks[i]…`.
    pub fn to_discrete_block(&self) -> Result<DiscreteBlock> {
        if self.blocks.is_empty() {
            return Err(Error::invalid("blocks", "c2d needs at least one block"));
        }
        let blocks = self
            .blocks
            .iter()
            .enumerate()
            .map(|(i, b)| b.to_block().map_err(|e| e.within(&format!("blocks[{i}]"))))
            .collect::<Result<Vec<_>>>()?;
        let method =
            match (self.method, self.prewarp) {
                (C2dMethod::Zoh, Some(_)) => return Err(Error::invalid(
                    "prewarp",
                    "prewarping applies to tustin only; zoh is exact at every frequency's samples",
                )),
                (C2dMethod::Zoh, None) => Discretization::Zoh,
                (C2dMethod::Tustin, prewarp) => Discretization::Tustin { prewarp },
            };
        c2d(&blocks, self.dt, method)
    }
}

impl LoopSpec {
    /// Whether any block is in z: the loop is then analysed as a
    /// discrete loop (see [`LoopSpec::to_discrete_loop`]).
    pub fn is_discrete(&self) -> bool {
        self.blocks.iter().any(BlockSpec::is_discrete)
    }

    /// The validated discrete loop; `prefix` as for
    /// [`LoopSpec::to_open_loop`]. Every block must be in z.
    pub fn to_discrete_loop(&self, prefix: &str) -> Result<DiscreteLoop> {
        let blocks = self
            .blocks
            .iter()
            .enumerate()
            .map(|(i, b)| {
                b.to_discrete_block()
                    .map_err(|e| e.within(&format!("{prefix}.blocks[{i}]")))
            })
            .collect::<Result<Vec<_>>>()?;
        DiscreteLoop::new(blocks).map_err(|e| e.within(prefix))
    }

    /// The validated loop; `prefix` is the path of this loop in the input
    /// (e.g. `loop` or `plant`), so errors read `loop.blocks[2].tf.den: …`.
    pub fn to_open_loop(&self, prefix: &str) -> Result<OpenLoop> {
        let blocks = self
            .blocks
            .iter()
            .enumerate()
            .map(|(i, b)| {
                b.to_block()
                    .map_err(|e| e.within(&format!("{prefix}.blocks[{i}]")))
            })
            .collect::<Result<Vec<_>>>()?;
        OpenLoop::new(blocks).map_err(|e| match e {
            Error::InvalidInput { field, reason } if field == "blocks" => {
                Error::invalid(format!("{prefix}.blocks"), reason)
            }
            other => other,
        })
    }
}
