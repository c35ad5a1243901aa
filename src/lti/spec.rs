//! Serialisable descriptions of blocks and loops: the JSON contract of the
//! CLI (`{"loop": {"blocks": [...]}}`), converted to validated models with
//! errors that carry the full field path (`loop.blocks[2].tf.den: ...`).

use serde::{Deserialize, Serialize};

use super::{Block, Delay, OpenLoop, PitchOutput, ShortPeriod, StateSpace, TransferFunction, Zpk};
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
        })
    }
}

impl LoopSpec {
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
