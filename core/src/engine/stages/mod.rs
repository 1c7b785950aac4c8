//! The stages of a frame in pipeline order, each written once over the numeric backend
//! ([`super::blocks::Numeric`], [`super::Steps`]); [`super::run_frame`] runs them:
//!
//! features (both images; the 1/4 trunk streamed in line buffers) → volume16 → context16 →
//! gru16 → ugrsm8 → context8 → gru8 → 1/4 features and context again (left) → mono head →
//! 1/4 features again (right) → ugrsm4 → gru4 → mono fit → mutual → dem. The 1/4 (and a
//! separable 1/8) ConvGRU runs in row bands (`gru`), bit-identical to the whole-frame one.

pub(crate) mod features;
pub(crate) mod gru;
pub(crate) mod heads;
pub(crate) mod ugrsm;
pub(crate) mod volume16;

pub(crate) use features::FeaturesStage;
pub(crate) use gru::gru_stage;
pub(crate) use heads::HeadStages;
pub(crate) use ugrsm::UgrsmStage;
pub(crate) use volume16::Volume16Stage;
