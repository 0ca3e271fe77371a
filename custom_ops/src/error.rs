//! Errors of the op contract.

/// A violation of an op's contract. The message always names the op and the input or attribute.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum OpError {
    #[error("unknown op type '{0}' in domain ai.dafstereo (known: SemiGlobalAggregation, LocalGuidedAggregation, PixelAdaptiveConv, DynamicLocalFilter, SegAwareBilateralFilter, Correlation1D, ConcatCostVolume)")]
    UnknownOp(String),
    #[error("{op}: attribute {attr} {problem}")]
    Attribute {
        op: &'static str,
        attr: String,
        problem: String,
    },
    #[error("{op}: input {input} {problem}")]
    Input {
        op: &'static str,
        input: &'static str,
        problem: String,
    },
    #[error("{op}: expected {expected} inputs, got {got}")]
    Arity {
        op: &'static str,
        expected: String,
        got: usize,
    },
}

impl OpError {
    pub(crate) fn attr(op: &'static str, attr: &str, problem: impl Into<String>) -> Self {
        OpError::Attribute {
            op,
            attr: attr.to_string(),
            problem: problem.into(),
        }
    }

    pub(crate) fn input(op: &'static str, input: &'static str, problem: impl Into<String>) -> Self {
        OpError::Input {
            op,
            input,
            problem: problem.into(),
        }
    }
}
