//! The stages of a frame in pipeline order, each written once over the numeric backend
//! ([`super::blocks::Numeric`], [`super::Steps`]); [`super::run_frame`] runs them:
//!
//! features (both images) → context → volume16 → gru16 → ugrsm8 → gru8 → mono head →
//! ugrsm4 → gru4 → mono fit → mutual → dem.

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
